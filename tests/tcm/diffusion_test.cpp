// The schedules against their closed forms, and the samplers with analytic denoisers: one that
// knows x_0 (every sampler must return it exactly), and the optimal denoiser of Gaussian data
// (x_0 ~ N(m, s²) per element), whose clean estimate has a closed form.
#include "pipeline/tcm/diffusion.h"

#include <gtest/gtest.h>

#include <cmath>

#include "sim/base/error.h"

namespace codiff::pipeline::tcm {
namespace {

TEST(NoiseSchedule, LinearAndCosineMatchTheirClosedForms) {
  const NoiseSchedule linear = NoiseSchedule::Linear(1000);
  EXPECT_DOUBLE_EQ(linear.beta(0), 1e-4);
  EXPECT_DOUBLE_EQ(linear.beta(999), 0.02);
  EXPECT_NEAR(linear.alpha_bar(1), (1 - 1e-4) * (1 - linear.beta(1)), 1e-15);
  EXPECT_EQ(linear.alpha_bar(-1), 1.0);
  const NoiseSchedule cosine = NoiseSchedule::Cosine(100);
  auto f = [](double u) {
    const double c = std::cos((u / 100 + 0.008) / 1.008 * M_PI / 2);
    return c * c;
  };
  for (const int t : {0, 10, 50, 90}) EXPECT_NEAR(cosine.alpha_bar(t), f(t + 1) / f(0), 1e-12);
  EXPECT_LE(cosine.beta(99), 0.999);  // clipped where f reaches 0
  for (int t = 1; t < 100; ++t) EXPECT_LT(cosine.alpha_bar(t), cosine.alpha_bar(t - 1));
}

TEST(NoiseSchedule, UnknownNamesAndStepCountsAreErrors) {
  EXPECT_EQ(NoiseSchedule::Named("cosine", 10, "tcm").steps(), 10);
  try {
    NoiseSchedule::Named("sigmoid", 10, "tcm config");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()),
              "tcm config: unknown noise schedule 'sigmoid' (linear | cosine)");
  }
  EXPECT_THROW(NoiseSchedule::Named("linear", 0, "tcm"), Error);
  EXPECT_THROW(NoiseSchedule::Linear(10, 0.0, 0.02), Error);  // β = 0: x̂0 would be 0 / 0
  EXPECT_THROW(ParseSampler("euler", "tcm"), Error);
  EXPECT_EQ(ParseSampler("ddim", "tcm"), Sampler::kDdim);
}

TEST(SamplingSteps, AreEvenlySpacedFromTheStartDownAndValidated) {
  EXPECT_EQ(SamplingSteps(999, 4), (std::vector<int>{999, 749, 499, 249}));
  EXPECT_EQ(SamplingSteps(9, 10), (std::vector<int>{9, 8, 7, 6, 5, 4, 3, 2, 1, 0}));
  EXPECT_EQ(SamplingSteps(299, 1), (std::vector<int>{299}));
  EXPECT_THROW(SamplingSteps(5, 7), Error);
  EXPECT_THROW(SamplingSteps(5, 0), Error);
}

// ε̂ of a denoiser that knows x_0.
Denoiser Oracle(const NoiseSchedule& schedule, const torch::Tensor& x0) {
  return [&schedule, x0](const torch::Tensor& x, int t) {
    const double a = schedule.alpha_bar(t);
    return (x - std::sqrt(a) * x0) / std::sqrt(1.0 - a);
  };
}

TEST(Sample, EverySamplerAndStepCountReturnsXZeroWithADenoiserThatKnowsIt) {
  torch::manual_seed(3);
  const torch::Tensor x0 = torch::randn({2, 8, 6, 6}, torch::kFloat64);
  for (const char* name : {"linear", "cosine"}) {
    const NoiseSchedule schedule = NoiseSchedule::Named(name, 200, "test");
    for (const Sampler sampler : {Sampler::kDdpm, Sampler::kDdim}) {
      for (const int k : {1, 2, 4, 8, 10}) {
        SCOPED_TRACE(std::string(name) + " k " + std::to_string(k));
        // From pure noise, and from x_0 noised to step 120 (a start from the base fusion).
        const torch::Tensor noise = torch::randn_like(x0);
        const torch::Tensor from_noise =
            Sample(sampler, schedule, Oracle(schedule, x0), noise, 199, k, 5);
        EXPECT_TRUE(torch::allclose(from_noise, x0, 1e-9, 1e-9));
        const torch::Tensor start = AddNoise(schedule, x0, noise, 120);
        EXPECT_TRUE(torch::allclose(
            Sample(sampler, schedule, Oracle(schedule, x0), start, 120, k, 5), x0, 1e-9, 1e-9));
      }
    }
  }
}

// Stage 2 noised from the base: the target noise of a latent noised from another (the base's)
// is the one whose one DDIM step lands on x_0, and of a latent noised from x_0 it is the noise.
// A batch of clean latents, a base 0.3 off them, and noise, drawn from `seed`.
struct LatentBatch {
  torch::Tensor x0, base, noise;
};
LatentBatch RandomLatents(std::uint64_t seed, std::vector<std::int64_t> shape) {
  torch::manual_seed(seed);
  LatentBatch l;
  l.x0 = torch::randn(shape, torch::kFloat64);
  l.base = l.x0 + 0.3 * torch::randn_like(l.x0);
  l.noise = torch::randn_like(l.x0);
  return l;
}

TEST(NoiseTowards, IsTheNoiseWhoseOneStepLandsOnXZero) {
  const auto [x0, base, noise] = RandomLatents(4, {2, 8, 6, 6});
  const NoiseSchedule schedule = NoiseSchedule::Named("cosine", 1000, "test");
  for (const int t : {0, 50, 250, 999}) {
    SCOPED_TRACE(t);
    EXPECT_TRUE(torch::allclose(NoiseTowards(schedule, AddNoise(schedule, x0, noise, t), x0, t),
                                noise, 1e-9, 1e-9));
    const torch::Tensor start = AddNoise(schedule, base, noise, t);
    const torch::Tensor target = NoiseTowards(schedule, start, x0, t);
    const Denoiser learnt = [&target](const torch::Tensor&, int) { return target; };
    EXPECT_TRUE(
        torch::allclose(Sample(Sampler::kDdim, schedule, learnt, start, t, 1, 5), x0, 1e-9, 1e-9));
  }
}

// Stage 2's batch: from the target each sample is AddNoise of its own latent at its own step and
// the noise to learn is the noise; from the base it is the base noised, and the noise to learn
// lands one step on the sample's x_0.
TEST(NoiseForTraining, NoisesTheTargetOrTheStartPerSample) {
  const auto [x0, base, noise] = RandomLatents(6, {3, 4, 5, 5});
  const NoiseSchedule schedule = NoiseSchedule::Named("cosine", 1000, "test");
  const std::vector<int> steps{0, 50, 250};
  const NoisedLatents target = NoiseForTraining(schedule, x0, torch::Tensor(), noise, steps);
  EXPECT_TRUE(torch::equal(target.target_noise, noise));
  const NoisedLatents from_base = NoiseForTraining(schedule, x0, base, noise, steps);
  for (std::size_t b = 0; b < steps.size(); ++b) {
    const auto i = static_cast<std::int64_t>(b);
    SCOPED_TRACE(steps[b]);
    EXPECT_TRUE(torch::allclose(target.z_t[i], AddNoise(schedule, x0[i], noise[i], steps[b]), 1e-12,
                                1e-12));
    EXPECT_TRUE(torch::allclose(from_base.z_t[i], AddNoise(schedule, base[i], noise[i], steps[b]),
                                1e-12, 1e-12));
    EXPECT_TRUE(torch::allclose(
        PredictClean(schedule, from_base.z_t[i], from_base.target_noise[i], steps[b]), x0[i], 1e-9,
        1e-9));
  }
  EXPECT_THROW(NoiseForTraining(schedule, x0, base, noise, {0, 50}), Error);
  EXPECT_THROW(NoiseForTraining(schedule, x0, base.slice(0, 0, 2), noise, steps), Error);
}

// Gaussian data x_0 ~ N(m, s²): x_t ~ N(sqrt(a) m, a s² + 1 − a) and the optimal
// ε̂ = sqrt(1 − a) (x_t − sqrt(a) m) / (a s² + 1 − a).
constexpr double kMean = 0.7, kStd = 0.5;
Denoiser GaussianOptimal(const NoiseSchedule& schedule) {
  return [&schedule](const torch::Tensor& x, int t) {
    const double a = schedule.alpha_bar(t);
    return std::sqrt(1.0 - a) * (x - std::sqrt(a) * kMean) / (a * kStd * kStd + 1.0 - a);
  };
}

TEST(Sample, OneAndTwoDdimStepsOfGaussianDataMatchTheUpdateByHand) {
  const NoiseSchedule schedule = NoiseSchedule::Linear(100);
  const torch::Tensor x = torch::tensor({-1.3, 0.2, 2.4}, torch::kFloat64);
  const double s2 = kStd * kStd;
  auto clean = [&](double xt, double a) {  // E[x_0 | x_t]
    return kMean + std::sqrt(a) * s2 * (xt - std::sqrt(a) * kMean) / (a * s2 + 1 - a);
  };
  auto eps = [&](double xt, double a) {
    return std::sqrt(1 - a) * (xt - std::sqrt(a) * kMean) / (a * s2 + 1 - a);
  };
  const torch::Tensor one =
      Sample(Sampler::kDdim, schedule, GaussianOptimal(schedule), x, 99, 1, 0);
  const torch::Tensor one_ddpm =
      Sample(Sampler::kDdpm, schedule, GaussianOptimal(schedule), x, 99, 1, 0);
  const torch::Tensor two =
      Sample(Sampler::kDdim, schedule, GaussianOptimal(schedule), x, 99, 2, 0);
  const double a99 = schedule.alpha_bar(99), a49 = schedule.alpha_bar(49);
  for (int i = 0; i < 3; ++i) {
    const double xt = x[i].item<double>();
    EXPECT_NEAR(one[i].item<double>(), clean(xt, a99), 1e-12);
    EXPECT_NEAR(one_ddpm[i].item<double>(), clean(xt, a99), 1e-12);  // the last step adds none
    const double x49 = std::sqrt(a49) * clean(xt, a99) + std::sqrt(1 - a49) * eps(xt, a99);
    EXPECT_NEAR(two[i].item<double>(), clean(x49, a49), 1e-12);
  }
}

// If x_t ~ q(x_t | x_0) and x_prev ~ q(x_prev | x_t, x_0), then x_prev ~ q(x_prev | x_0) =
// N(sqrt(ᾱ_prev) x_0, 1 − ᾱ_prev): one DDPM step with the oracle, over n = 200 000 draws, has that
// mean and variance within 5 standard errors (σ / sqrt(n) and σ² sqrt(2 / n)).
TEST(DdpmStep, ThePosteriorOfAnOracleKeepsTheForwardMarginal) {
  const NoiseSchedule schedule = NoiseSchedule::Cosine(100);
  const std::int64_t n = 200000;
  const double x0_value = 0.6;
  const torch::Tensor x0 = torch::full({n}, x0_value, torch::kFloat64);
  torch::Generator g = at::detail::createCPUGenerator(11);
  for (const auto& [t, t_prev] : std::vector<std::pair<int, int>>{{50, 49}, {80, 20}}) {
    SCOPED_TRACE(t);
    const torch::Tensor x_t = AddNoise(schedule, x0, torch::randn({n}, g, torch::kFloat64), t);
    const torch::Tensor z = torch::randn({n}, g, torch::kFloat64);
    const torch::Tensor eps = Oracle(schedule, x0)(x_t, t);
    const torch::Tensor x_prev = DdpmStep(schedule, x_t, eps, t, t_prev, z);
    const double a = schedule.alpha_bar(t_prev), variance = 1 - a;
    EXPECT_NEAR(x_prev.mean().item<double>(), std::sqrt(a) * x0_value, 5 * std::sqrt(variance / n));
    EXPECT_NEAR(x_prev.var().item<double>(), variance, 5 * variance * std::sqrt(2.0 / n));
  }
}

TEST(Sample, DdpmIsDeterministicForASeedAndDdimIgnoresIt) {
  const NoiseSchedule schedule = NoiseSchedule::Linear(50);
  const Denoiser zero = [](const torch::Tensor& x, int) { return torch::zeros_like(x); };
  const torch::Tensor x = torch::ones({64});
  const torch::Tensor a = Sample(Sampler::kDdpm, schedule, zero, x, 49, 8, 1);
  EXPECT_TRUE(torch::equal(a, Sample(Sampler::kDdpm, schedule, zero, x, 49, 8, 1)));
  EXPECT_FALSE(torch::equal(a, Sample(Sampler::kDdpm, schedule, zero, x, 49, 8, 2)));
  EXPECT_TRUE(torch::equal(Sample(Sampler::kDdim, schedule, zero, x, 49, 8, 1),
                           Sample(Sampler::kDdim, schedule, zero, x, 49, 8, 2)));
}

TEST(Sample, BadStartStepsAndDenoiserShapesAreErrors) {
  const NoiseSchedule schedule = NoiseSchedule::Linear(50);
  const Denoiser zero = [](const torch::Tensor& x, int) { return torch::zeros_like(x); };
  const torch::Tensor x = torch::ones({4});
  EXPECT_THROW(Sample(Sampler::kDdim, schedule, zero, x, 50, 1, 0), Error);
  EXPECT_THROW(Sample(Sampler::kDdim, schedule, zero, x, -1, 1, 0), Error);
  const Denoiser wrong = [](const torch::Tensor&, int) { return torch::zeros({5}); };
  EXPECT_THROW(Sample(Sampler::kDdim, schedule, wrong, x, 49, 1, 0), Error);
}

}  // namespace
}  // namespace codiff::pipeline::tcm
