// The feature warp against closed forms: exact cell shifts and quarter turns, and a field that is
// linear in metres, which bilinear sampling reproduces exactly at any pose.
#include "pipeline/fusion/warp.h"

#include <gtest/gtest.h>

#include <cmath>

#include "sim/error.h"

namespace codiff::pipeline::fusion {
namespace {

// 40 × 30 cells of 0.8 m, not centred on the origin, to catch a missing grid centre.
FeatureGrid TestGrid() {
  FeatureGrid g;
  g.x_min = -20.0, g.x_max = 12.0, g.nx = 40;
  g.y_min = -8.0, g.y_max = 16.0, g.ny = 30;
  return g;
}

Eigen::Vector2d CellCentre(const FeatureGrid& g, std::int64_t ix, std::int64_t iy) {
  const double cx = (g.x_max - g.x_min) / g.nx, cy = (g.y_max - g.y_min) / g.ny;
  return {g.x_min + (ix + 0.5) * cx, g.y_min + (iy + 0.5) * cy};
}

TEST(Warp, IdentityReturnsTheMapAndAFullMask) {
  const FeatureGrid g = TestGrid();
  const torch::Tensor f = torch::rand({3, g.ny, g.nx});
  const WarpedFeatures w = WarpToEgo(f, {0, 0, 0}, g);
  // float32 sample positions are off by ~nx/2 · 1.2e-7 cells, values in [0, 1): errors < 1e-5.
  EXPECT_TRUE(torch::allclose(w.features, f, 0.0, 1e-5));
  EXPECT_EQ(w.mask.sum().item<double>(), static_cast<double>(g.nx * g.ny));
}

TEST(Warp, AShiftByWholeCellsMovesEveryCellAndMasksWhatTheSenderCannotSee) {
  // The sender sits 3 cells ahead of the ego (+x): what it sees at cell ix is at ego cell ix + 3.
  const FeatureGrid g = TestGrid();
  const torch::Tensor f = torch::rand({2, g.ny, g.nx});
  const WarpedFeatures w = WarpToEgo(f, {3 * 0.8, 0, 0}, g);
  using torch::indexing::None;
  using torch::indexing::Slice;
  EXPECT_TRUE(torch::allclose(w.features.index({Slice(), Slice(), Slice(3, None)}),
                              f.index({Slice(), Slice(), Slice(None, -3)}), 0.0, 1e-5));
  EXPECT_EQ(w.features.index({Slice(), Slice(), Slice(None, 3)}).abs().max().item<double>(), 0.0);
  EXPECT_EQ(w.mask.sum().item<double>(), static_cast<double>((g.nx - 3) * g.ny));
  EXPECT_EQ(w.mask.index({0, Slice(), Slice(None, 3)}).sum().item<double>(), 0.0);
}

TEST(Warp, AQuarterTurnPutsEachSenderCellWhereTheRotationSendsIt) {
  // A square grid centred on the origin: a quarter turn maps cell centres onto cell centres.
  FeatureGrid g;
  g.x_min = g.y_min = -8.0, g.x_max = g.y_max = 8.0, g.nx = g.ny = 20;
  torch::Tensor f = torch::zeros({1, g.ny, g.nx});
  const std::int64_t ix = 15, iy = 4;
  f.index_put_({0, iy, ix}, 1.0);
  const WarpedFeatures w = WarpToEgo(f, {0, 0, M_PI / 2}, g);
  // p_e = R(90°) p_s: (x, y) -> (-y, x).
  const Eigen::Vector2d p_s = CellCentre(g, ix, iy), p_e(-p_s.y(), p_s.x());
  const auto ex = static_cast<std::int64_t>(std::floor((p_e.x() - g.x_min) / 0.8));
  const auto ey = static_cast<std::int64_t>(std::floor((p_e.y() - g.y_min) / 0.8));
  EXPECT_NEAR(w.features.index({0, ey, ex}).item<double>(), 1.0, 1e-5);
  EXPECT_NEAR(w.features.sum().item<double>(), 1.0, 1e-5);
}

TEST(Warp, ALinearFieldIsReproducedExactlyAtAnyPose) {
  // f(p) = a · p + b in the sender's frame. Bilinear sampling is exact for it wherever the four
  // neighbours of the sample lie inside the sender's grid.
  const FeatureGrid g = TestGrid();
  const Eigen::Vector2d a(0.3, -0.7);
  const double b = 2.0;
  torch::Tensor f = torch::empty({1, g.ny, g.nx}, torch::kFloat64);
  auto acc = f.accessor<double, 3>();
  for (std::int64_t iy = 0; iy < g.ny; ++iy) {
    for (std::int64_t ix = 0; ix < g.nx; ++ix) acc[0][iy][ix] = a.dot(CellCentre(g, ix, iy)) + b;
  }
  const calib::Pose2d X_e_s{2.3, -1.1, 0.52};  // 30° and an offset that is no whole cell
  const WarpedFeatures w = WarpToEgo(f, X_e_s, g);
  const calib::Pose2d X_s_e = calib::Inverse(X_e_s);
  const auto out = w.features.accessor<double, 3>();
  const auto mask = w.mask.accessor<double, 3>();
  int checked = 0;
  for (std::int64_t iy = 0; iy < g.ny; ++iy) {
    for (std::int64_t ix = 0; ix < g.nx; ++ix) {
      const Eigen::Vector2d p_e = CellCentre(g, ix, iy);
      const Eigen::Vector2d p_s = (calib::ToMatrix(X_s_e) * p_e.homogeneous()).head<2>();
      const bool inside =
          p_s.x() > g.x_min && p_s.x() < g.x_max && p_s.y() > g.y_min && p_s.y() < g.y_max;
      EXPECT_EQ(mask[0][iy][ix], inside ? 1.0 : 0.0) << ix << "," << iy;
      // At least one cell (0.8 m) from the border: every bilinear neighbour is a real cell.
      if (p_s.x() < g.x_min + 0.8 || p_s.x() > g.x_max - 0.8 || p_s.y() < g.y_min + 0.8 ||
          p_s.y() > g.y_max - 0.8) {
        continue;
      }
      EXPECT_NEAR(out[0][iy][ix], a.dot(p_s) + b, 1e-9) << ix << "," << iy;
      ++checked;
    }
  }
  EXPECT_GT(checked, g.nx * g.ny / 3);
}

TEST(Warp, GradientsReachTheSendersFeatures) {
  const FeatureGrid g = TestGrid();
  const torch::Tensor f = torch::rand({2, g.ny, g.nx}).requires_grad_(true);
  WarpToEgo(f, {1.0, 0.5, 0.2}, g).features.sum().backward();
  EXPECT_GT(f.grad().abs().sum().item<double>(), 0.0);
}

TEST(Warp, AMapOfAnotherShapeIsAnError) {
  const FeatureGrid g = TestGrid();
  EXPECT_THROW(WarpToEgo(torch::zeros({2, g.nx, g.ny}), {0, 0, 0}, g), Error);
  EXPECT_THROW(WarpToEgo(torch::zeros({g.ny, g.nx}), {0, 0, 0}, g), Error);
}

}  // namespace
}  // namespace codiff::pipeline::fusion
