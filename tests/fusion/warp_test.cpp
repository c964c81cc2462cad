// The feature warp against closed forms: exact cell shifts and quarter turns, and a field that is
// linear in metres, which bilinear sampling reproduces exactly at any pose.
#include "pipeline/fusion/warp.h"

#include <gtest/gtest.h>

#include <cmath>

#include "sim/base/error.h"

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

// A Gaussian blob of σ = 1.5 cells centred at `p` (m), float64.
torch::Tensor Blob(const FeatureGrid& g, const Eigen::Vector2d& p) {
  torch::Tensor f = torch::empty({1, g.ny, g.nx}, torch::kFloat64);
  auto acc = f.accessor<double, 3>();
  const double sigma = 1.5 * 0.8;
  for (std::int64_t iy = 0; iy < g.ny; ++iy) {
    for (std::int64_t ix = 0; ix < g.nx; ++ix) {
      acc[0][iy][ix] = std::exp(-(CellCentre(g, ix, iy) - p).squaredNorm() / (2 * sigma * sigma));
    }
  }
  return f;
}

// The value-weighted centroid of channel 0 (m).
Eigen::Vector2d Centroid(const FeatureGrid& g, const torch::Tensor& f) {
  const auto acc = f.accessor<double, 3>();
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  double total = 0;
  for (std::int64_t iy = 0; iy < g.ny; ++iy) {
    for (std::int64_t ix = 0; ix < g.nx; ++ix) {
      sum += acc[0][iy][ix] * CellCentre(g, ix, iy);
      total += acc[0][iy][ix];
    }
  }
  return sum / total;
}

TEST(Warp, ABlobMovesWhereThePoseSendsItInBothDirectionsUpToTheGridEdge) {
  // Blobs 3 cells (2 σ) from the sender's border and in its middle, poses with turns and
  // offsets of no whole cell, each and its inverse: the centroid of the bilinearly resampled
  // blob lies within 0.1 cell of R p_s + t (the border truncates ~0.03 cell of it).
  const FeatureGrid g = TestGrid();
  const std::vector<Eigen::Vector2d> blobs{{-17.0, 0.0}, {0.0, 13.0}, {-4.0, 4.0}};
  const std::vector<calib::Pose2d> poses{{1.3, -0.7, 0.3}, {-2.25, 1.9, -1.1}, {0.37, 0.0, 3.0}};
  int checked = 0;
  for (const calib::Pose2d& X_e_s : poses) {
    for (const calib::Pose2d& X : {X_e_s, calib::Inverse(X_e_s)}) {
      for (const Eigen::Vector2d& p_s : blobs) {
        const Eigen::Vector2d p_e = (calib::ToMatrix(X) * p_s.homogeneous()).head<2>();
        // Only blobs that land at least 3 σ inside the ego's grid keep their centroid.
        if (p_e.x() < g.x_min + 3.6 || p_e.x() > g.x_max - 3.6 || p_e.y() < g.y_min + 3.6 ||
            p_e.y() > g.y_max - 3.6) {
          continue;
        }
        const WarpedFeatures w = WarpToEgo(Blob(g, p_s), X, g);
        EXPECT_LT((Centroid(g, w.features) - p_e).norm(), 0.1 * 0.8)
            << "pose " << X.x << "," << X.y << "," << X.theta << " blob " << p_s.transpose();
        // The blob's cells are ones the sender sees.
        const auto ex = static_cast<std::int64_t>((p_e.x() - g.x_min) / 0.8);
        const auto ey = static_cast<std::int64_t>((p_e.y() - g.y_min) / 0.8);
        EXPECT_EQ(w.mask[0][ey][ex].item<double>(), 1.0);
        ++checked;
      }
    }
  }
  EXPECT_GE(checked, 6);  // of 18; the others land too close to the ego grid's edge
}

TEST(Warp, ThereAndBackReturnsASmoothMapWithinTheInterpolationBound) {
  // f = sin(k·p) with a wavelength of 12 cells. Bilinear interpolation errs by at most
  // h² (kx² + ky²) / 8 per pass (h the cell); two passes, twice that.
  const FeatureGrid g = TestGrid();
  const double h = 0.8, kx = 2 * M_PI / (12 * h), ky = 2 * M_PI / (15 * h);
  torch::Tensor f = torch::empty({1, g.ny, g.nx}, torch::kFloat64);
  auto acc = f.accessor<double, 3>();
  for (std::int64_t iy = 0; iy < g.ny; ++iy) {
    for (std::int64_t ix = 0; ix < g.nx; ++ix) {
      const Eigen::Vector2d p = CellCentre(g, ix, iy);
      acc[0][iy][ix] = std::sin(kx * p.x() + ky * p.y());
    }
  }
  const calib::Pose2d X_e_s{1.7, -0.9, 0.35};
  const WarpedFeatures there = WarpToEgo(f, X_e_s, g);
  const WarpedFeatures back = WarpToEgo(there.features, calib::Inverse(X_e_s), g);
  const double bound = 2 * h * h * (kx * kx + ky * ky) / 8;
  int checked = 0;
  const auto out = back.features.accessor<double, 3>();
  for (std::int64_t iy = 0; iy < g.ny; ++iy) {
    for (std::int64_t ix = 0; ix < g.nx; ++ix) {
      // Cells whose round trip stays a cell away from both grids' borders.
      const Eigen::Vector2d p = CellCentre(g, ix, iy);
      const Eigen::Vector2d q = (calib::ToMatrix(X_e_s) * p.homogeneous()).head<2>();
      auto deep = [&g](const Eigen::Vector2d& v) {
        return v.x() > g.x_min + 1.6 && v.x() < g.x_max - 1.6 && v.y() > g.y_min + 1.6 &&
               v.y() < g.y_max - 1.6;
      };
      if (!deep(p) || !deep(q)) continue;
      EXPECT_NEAR(out[0][iy][ix], acc[0][iy][ix], bound) << ix << "," << iy;
      ++checked;
    }
  }
  EXPECT_GT(checked, g.nx * g.ny / 4);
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

TEST(MoveObjectCells, AMovingCarsCellsGoWithItAndItsOldPlaceIsCleared) {
  // A 4 × 2 m car centred on cell (10, 12), moving 3 cells (2.4 m) along +x. Its footprint holds
  // the cells whose centres lie within 2 m in x and 1 m in y of its centre: ix 8..12, iy 11..13.
  const FeatureGrid g = TestGrid();
  const torch::Tensor f = torch::rand({2, g.ny, g.nx}) + 0.5;  // no zeros of its own
  Box3d car;
  car.center << CellCentre(g, 10, 12), 0.0;
  car.size = {4.0, 2.0, 1.5};
  const torch::Tensor moved =
      MoveObjectCells(f, {{car, Eigen::Vector2d(3 * 0.8, 0.0)}}, g, /*margin_m=*/0.0);
  for (std::int64_t iy = 0; iy < g.ny; ++iy) {
    for (std::int64_t ix = 0; ix < g.nx; ++ix) {
      const bool row = iy >= 11 && iy <= 13;
      const torch::Tensor got = moved.index({torch::indexing::Slice(), iy, ix});
      if (row && ix >= 11 && ix <= 15) {  // where it is now: read from 3 cells back
        EXPECT_TRUE(
            torch::allclose(got, f.index({torch::indexing::Slice(), iy, ix - 3}), 0.0, 1e-5))
            << ix << ", " << iy;
      } else if (row && ix >= 8 && ix <= 10) {  // where it was and is no more
        EXPECT_EQ(got.abs().max().item<double>(), 0.0) << ix << ", " << iy;
      } else {  // the rest as it was, bit for bit
        EXPECT_TRUE(torch::equal(got, f.index({torch::indexing::Slice(), iy, ix})))
            << ix << ", " << iy;
      }
    }
  }
}

TEST(MoveObjectCells, ATurnedBoxMovesAlongItsShiftAndStandingBoxesChangeNothing) {
  // A car turned 90° (its length along y) centred on cell (20, 15), moving 2 cells along -y:
  // footprint |x| <= 1 m, |y| <= 2 m about its centre, so ix 19..21 and iy 13..17 -> 11..15.
  const FeatureGrid g = TestGrid();
  const torch::Tensor f = torch::rand({1, g.ny, g.nx}) + 0.5;
  Box3d car;
  car.center << CellCentre(g, 20, 15), 0.0;
  car.size = {4.0, 2.0, 1.5};
  car.yaw = M_PI / 2;
  const torch::Tensor moved =
      MoveObjectCells(f, {{car, Eigen::Vector2d(0.0, -2 * 0.8)}}, g, /*margin_m=*/0.0);
  using torch::indexing::Slice;
  EXPECT_TRUE(torch::allclose(moved.index({0, Slice(11, 16), Slice(19, 22)}),
                              f.index({0, Slice(13, 18), Slice(19, 22)}), 0.0, 1e-5));
  EXPECT_EQ(moved.index({0, Slice(16, 18), Slice(19, 22)}).abs().max().item<double>(), 0.0);
  EXPECT_TRUE(
      torch::equal(moved.index({0, Slice(), Slice(0, 19)}), f.index({0, Slice(), Slice(0, 19)})));
  // A standing box (zero shift) leaves the map as it is, bit for bit.
  EXPECT_TRUE(torch::equal(MoveObjectCells(f, {{car, Eigen::Vector2d::Zero()}}, g, 0.4), f));
  EXPECT_THROW(MoveObjectCells(torch::zeros({g.ny, g.nx}), {}, g, 0.0), Error);
}

TEST(MoveObjectCells, EveryCellFollowsTheRuleForTurnedBoxesWithAMarginAcrossTheGridsEdge) {
  // The rule, cell by cell: a cell inside a box's new place (grown by the margin) reads from its
  // place before the move (zero off the grid), else one inside an old place is cleared, else it
  // keeps its value. Shifts by whole cells, so that every read lands on a cell centre.
  const FeatureGrid g = TestGrid();
  const torch::Tensor f = torch::rand({1, g.ny, g.nx}) + 0.5;
  const double margin = 0.4, cell = 0.8;
  std::vector<ObjectMotion> motions(3);
  motions[0].box.center << CellCentre(g, 1, 2), 0.0;  // across the low corner, moving in
  motions[0].box.size = {4.5, 2.0, 1.5};
  motions[0].box.yaw = 0.5;
  motions[0].shift = {2 * cell, 1 * cell};
  motions[1].box.center << CellCentre(g, 38, 20), 0.0;  // leaving across the +x edge
  motions[1].box.size = {12.0, 2.5, 3.0};               // a bus, turned 120°
  motions[1].box.yaw = 2.1;
  motions[1].shift = {3 * cell, -2 * cell};
  motions[2].box.center << CellCentre(g, 20, 10), 0.0;
  motions[2].box.size = {1.8, 0.6, 1.7};  // a cyclist turned -60°
  motions[2].box.yaw = -1.05;
  motions[2].shift = {0.0, 4 * cell};
  const torch::Tensor moved = MoveObjectCells(f, motions, g, margin);
  const auto inside = [&](const Box3d& box, const Eigen::Vector2d& at, const Eigen::Vector2d& p) {
    const Eigen::Vector2d local = Eigen::Rotation2Dd(-box.yaw) * (p - at);
    return std::abs(local.x()) <= 0.5 * box.size.x() + margin &&
           std::abs(local.y()) <= 0.5 * box.size.y() + margin;
  };
  int read = 0, cleared = 0;
  for (std::int64_t iy = 0; iy < g.ny; ++iy) {
    for (std::int64_t ix = 0; ix < g.nx; ++ix) {
      const Eigen::Vector2d p = CellCentre(g, ix, iy);
      double expected = f[0][iy][ix].item<double>();
      bool was = false, is = false;
      for (const ObjectMotion& m : motions) was = was || inside(m.box, m.box.center.head<2>(), p);
      for (const ObjectMotion& m : motions) {
        if (inside(m.box, m.box.center.head<2>() + m.shift, p)) {
          const std::int64_t sx = ix - std::lround(m.shift.x() / cell);
          const std::int64_t sy = iy - std::lround(m.shift.y() / cell);
          const bool on = sx >= 0 && sx < g.nx && sy >= 0 && sy < g.ny;
          expected = on ? f[0][sy][sx].item<double>() : 0.0;
          is = true, ++read;
          break;
        }
      }
      if (!is && was) expected = 0.0, ++cleared;
      EXPECT_NEAR(moved[0][iy][ix].item<double>(), expected, 1e-5) << ix << ", " << iy;
    }
  }
  EXPECT_GT(read, 20);  // the boxes cover cells, so the rule was exercised
  EXPECT_GT(cleared, 10);
}

}  // namespace
}  // namespace codiff::pipeline::fusion
