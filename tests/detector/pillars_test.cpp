// Pillarisation against a brute-force reference, and its handling of bad points.
#include "pipeline/detector/pillars.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>

#include "sim/base/random.h"

namespace codiff::pipeline {
namespace {

GridConfig SmallGrid() {
  GridConfig g;
  g.x_min = -4, g.x_max = 4, g.y_min = -2, g.y_max = 2, g.z_min = -1, g.z_max = 3;
  g.pillar_size = 0.5;
  g.max_points_per_pillar = 4;
  g.max_pillars = 1000;
  return g;
}

TEST(Pillars, MatchesBruteForce) {
  const GridConfig g = SmallGrid();
  Rng rng(3);
  std::vector<float> x, y, z, in;
  for (int i = 0; i < 3000; ++i) {  // ~ 23 points per pillar: the cap of 4 matters
    x.push_back(static_cast<float>(-5 + 10 * rng.Uniform()));
    y.push_back(static_cast<float>(-3 + 6 * rng.Uniform()));
    z.push_back(static_cast<float>(-2 + 6 * rng.Uniform()));
    in.push_back(static_cast<float>(rng.Uniform()));
  }
  PillarBatch batch;
  Pillarizer pillarizer(g);
  pillarizer.Run(x.data(), y.data(), z.data(), in.data(), x.size(), &batch);

  // Reference: the first 4 points of each cell in input order, pillars by first point.
  std::map<int, std::vector<int>> members;
  std::vector<int> order;
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (x[i] < -4 || x[i] >= 4 || y[i] < -2 || y[i] >= 2 || z[i] < -1 || z[i] >= 3) continue;
    const int cell = static_cast<int>(std::floor((y[i] + 2) / 0.5)) * 16 +
                     static_cast<int>(std::floor((x[i] + 4) / 0.5));
    if (!members.count(cell)) order.push_back(cell);
    if (members[cell].size() < 4) members[cell].push_back(static_cast<int>(i));
  }
  ASSERT_EQ(batch.pillars, static_cast<int>(order.size()));
  for (int p = 0; p < batch.pillars; ++p) {
    ASSERT_EQ(batch.cells[p], order[p]);
    const std::vector<int>& m = members[order[p]];
    ASSERT_EQ(batch.counts[p], static_cast<int>(m.size()));
    double mx = 0, my = 0, mz = 0;
    for (int i : m) mx += x[i], my += y[i], mz += z[i];
    mx /= m.size(), my /= m.size(), mz /= m.size();
    const int column = order[p] % 16, row = order[p] / 16;
    const double cx = -4 + (column + 0.5) * 0.5, cy = -2 + (row + 0.5) * 0.5;
    for (std::size_t k = 0; k < 4; ++k) {
      const float* f = &batch.features[(static_cast<std::size_t>(p) * 4 + k) * kPillarFeatures];
      if (k >= m.size()) {
        for (int j = 0; j < kPillarFeatures; ++j) EXPECT_EQ(f[j], 0.f);
        continue;
      }
      const int i = m[k];
      const double expected[kPillarFeatures] = {x[i],      y[i],      z[i],      in[i],
                                                x[i] - mx, y[i] - my, z[i] - mz, x[i] - cx,
                                                y[i] - cy, z[i] - 1.0};
      for (int j = 0; j < kPillarFeatures; ++j) EXPECT_NEAR(f[j], expected[j], 1e-5) << j;
    }
  }
}

TEST(Pillars, DropsNonFiniteAndOutsidePointsAndHonoursTheCaps) {
  GridConfig g = SmallGrid();
  g.max_pillars = 2;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<float> x{nan, 0.1f, inf, 9.f, 0.2f, 2.1f, -3.9f, 0.3f, 0.3f, 0.3f, 0.3f};
  std::vector<float> y{0.f, 0.1f, 0.f, 0.f, 0.1f, 0.1f, 0.1f, 0.1f, 0.1f, 0.1f, 0.1f};
  std::vector<float> z(x.size(), 0.f), in(x.size(), 0.5f);
  in[4] = nan;
  PillarBatch batch;
  Pillarizer(g).Run(x.data(), y.data(), z.data(), in.data(), x.size(), &batch);
  EXPECT_EQ(batch.pillars, 2);
  EXPECT_EQ(batch.counts[0], 4);       // points 1, 7, 8, 9 (cap 4; 10 dropped)
  EXPECT_EQ(batch.counts[1], 1);       // point 5; point 6 would be a third pillar
  EXPECT_EQ(batch.points_dropped, 6);  // NaN x, inf x, x = 9, NaN intensity, pillar cap, point cap
}

TEST(Pillars, EmptyCloudGivesNoPillars) {
  PillarBatch batch;
  Pillarizer(SmallGrid()).Run(nullptr, nullptr, nullptr, nullptr, 0, &batch);
  EXPECT_EQ(batch.pillars, 0);
}

}  // namespace
}  // namespace codiff::pipeline
