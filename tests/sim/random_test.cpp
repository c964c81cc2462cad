#include "sim/base/random.h"

#include <gtest/gtest.h>

#include <cmath>

namespace codiff::sim {
namespace {

TEST(Rng, SameSeedSameStreamOtherSeedOtherStream) {
  Rng a(42), b(42), c(43);
  bool differs = false;
  for (int i = 0; i < 100; ++i) {
    const std::uint64_t x = a.Next();
    EXPECT_EQ(x, b.Next());
    differs = differs || x != c.Next();
  }
  EXPECT_TRUE(differs);
}

TEST(Rng, MomentsOfGaussianAndLaplace) {
  // Over n = 100k draws the standard error of the mean is 1/sqrt(n) ~ 0.003 and of the variance
  // ~ sqrt(2/n) ~ 0.0045 (Gaussian); bounds are 5 standard errors.
  Rng rng(7);
  const int n = 100000;
  double sum = 0, sum2 = 0, lsum = 0, labs = 0;
  for (int i = 0; i < n; ++i) {
    const double g = rng.Gaussian();
    sum += g;
    sum2 += g * g;
    const double l = rng.Laplace();
    lsum += l;
    labs += std::fabs(l);
  }
  EXPECT_NEAR(sum / n, 0.0, 0.016);
  EXPECT_NEAR(sum2 / n, 1.0, 0.023);
  EXPECT_NEAR(lsum / n, 0.0, 0.023);  // Laplace(b=1): variance 2
  EXPECT_NEAR(labs / n, 1.0, 0.016);  // E|X| = b, sd 1
}

TEST(Rng, BelowStaysInRange) {
  Rng rng(1);
  int counts[5] = {};
  for (int i = 0; i < 5000; ++i) {
    const auto k = rng.Below(5);
    ASSERT_LT(k, 5u);
    ++counts[k];
  }
  for (int c : counts) EXPECT_NEAR(c, 1000, 150);  // binomial sd ~ 28
}

}  // namespace
}  // namespace codiff::sim
