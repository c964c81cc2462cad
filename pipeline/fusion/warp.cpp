#include "pipeline/fusion/warp.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "sim/base/error.h"

namespace codiff::pipeline::fusion {

FeatureGrid FeatureGrid::OfDetector(const DetectorConfig& config, int stride) {
  FeatureGrid g;
  g.x_min = config.grid.x_min, g.x_max = config.grid.x_max;
  g.y_min = config.grid.y_min, g.y_max = config.grid.y_max;
  g.nx = config.head_nx() / stride, g.ny = config.head_ny() / stride;
  return g;
}

Eigen::Matrix<double, 2, 3> NormalisedAffine(const calib::Pose2d& X_e_s, const FeatureGrid& grid) {
  // p = S u + c in metres; p_s = R p_e + t with (R, t) = X_s_e; u_s = S⁻¹ R S u_e + S⁻¹ (R c + t −
  // c).
  const calib::Pose2d X_s_e = calib::Inverse(X_e_s);
  const Eigen::Matrix3d m = calib::ToMatrix(X_s_e);
  const Eigen::Matrix2d r = m.topLeftCorner<2, 2>();
  const Eigen::Vector2d t = m.topRightCorner<2, 1>();
  const Eigen::Vector2d c(0.5 * (grid.x_min + grid.x_max), 0.5 * (grid.y_min + grid.y_max));
  const Eigen::Vector2d h(0.5 * (grid.x_max - grid.x_min), 0.5 * (grid.y_max - grid.y_min));
  const Eigen::Matrix2d s = h.asDiagonal(), s_inv = h.cwiseInverse().asDiagonal();
  Eigen::Matrix<double, 2, 3> theta;
  theta.leftCols<2>() = s_inv * r * s;
  theta.col(2) = s_inv * (r * c + t - c);
  return theta;
}

WarpedFeatures WarpToEgo(const torch::Tensor& features, const calib::Pose2d& X_e_s,
                         const FeatureGrid& grid) {
  if (features.dim() != 3 || features.size(1) != grid.ny || features.size(2) != grid.nx) {
    throw MakeError("WarpToEgo: expected features [C, ", grid.ny, ", ", grid.nx, "], got ",
                    features.sizes());
  }
  const Eigen::Matrix<double, 2, 3> theta = NormalisedAffine(X_e_s, grid);
  const torch::Tensor affine =
      torch::tensor({theta(0, 0), theta(0, 1), theta(0, 2), theta(1, 0), theta(1, 1), theta(1, 2)},
                    features.options())
          .view({1, 2, 3});
  const torch::Tensor input = features.unsqueeze(0);
  // Sampling positions of every ego cell in the sender's normalised coordinates: [1, ny, nx, 2].
  const torch::Tensor where =
      torch::nn::functional::affine_grid(affine, input.sizes(), /*align_corners=*/false);
  namespace F = torch::nn::functional;
  const torch::Tensor warped = F::grid_sample(input, where,
                                              F::GridSampleFuncOptions()
                                                  .mode(torch::kBilinear)
                                                  .padding_mode(torch::kZeros)
                                                  .align_corners(false));
  const torch::Tensor inside = (where.abs() <= 1.0).all(/*dim=*/3).to(features.dtype());
  // Exactly zero where the sender sees nothing (rounding leaves ~1e-7 of a border cell there).
  return {warped.squeeze(0) * inside, inside};
}

namespace {

// The motions that move anything: a non-zero, finite shift of a finite box.
std::vector<const ObjectMotion*> MovingObjects(const std::vector<ObjectMotion>& motions) {
  std::vector<const ObjectMotion*> moving;
  for (const ObjectMotion& m : motions) {
    if (m.shift.squaredNorm() > 0 && m.shift.allFinite() && m.box.center.allFinite() &&
        m.box.size.allFinite()) {
      moving.push_back(&m);
    }
  }
  return moving;
}

// The grid's cells in metres: their size and centres.
struct Cells {
  explicit Cells(const FeatureGrid& g)
      : grid(g),
        nx(g.nx),
        ny(g.ny),
        size_x((g.x_max - g.x_min) / g.nx),
        size_y((g.y_max - g.y_min) / g.ny) {}
  Eigen::Vector2d Centre(std::int64_t ix, std::int64_t iy) const {
    return Eigen::Vector2d(grid.x_min + (ix + 0.5) * size_x, grid.y_min + (iy + 0.5) * size_y);
  }
  const FeatureGrid& grid;
  std::int64_t nx, ny;
  double size_x, size_y;
};

// The cells that can be inside a moving box grown by the margin, at its old or new place: those
// within its circumcircle about either centre (1; every other cell 0).
std::vector<std::uint8_t> NearCells(const std::vector<const ObjectMotion*>& moving,
                                    const Cells& cells, double margin_m) {
  const FeatureGrid& grid = cells.grid;
  std::vector<std::uint8_t> near(static_cast<std::size_t>(cells.nx * cells.ny), 0);
  const auto first = [](double v, std::int64_t n) {
    return static_cast<std::int64_t>(std::clamp(std::floor(v), 0.0, static_cast<double>(n)));
  };
  for (const ObjectMotion* m : moving) {
    const double r = std::hypot(0.5 * m->box.size.x() + margin_m, 0.5 * m->box.size.y() + margin_m);
    for (const Eigen::Vector2d& at : {Eigen::Vector2d(m->box.center.head<2>()),
                                      Eigen::Vector2d(m->box.center.head<2>() + m->shift)}) {
      const std::int64_t x0 = first((at.x() - r - grid.x_min) / cells.size_x, cells.nx);
      const std::int64_t x1 = first((at.x() + r - grid.x_min) / cells.size_x + 1, cells.nx);
      const std::int64_t y0 = first((at.y() - r - grid.y_min) / cells.size_y, cells.ny);
      const std::int64_t y1 = first((at.y() + r - grid.y_min) / cells.size_y + 1, cells.ny);
      for (std::int64_t iy = y0; iy < y1; ++iy) {
        std::fill(near.begin() + iy * cells.nx + x0, near.begin() + iy * cells.nx + x1,
                  std::uint8_t{1});
      }
    }
  }
  return near;
}

// Where each cell reads from, in grid_sample's normalised coordinates (x, y per cell), whether
// it keeps anything, and whether a box touched it: cleared where an object was, then filled from
// its old place where it is now.
struct CellSources {
  std::vector<float> from, keep;
  std::vector<std::uint8_t> touched;
};

CellSources SourcesOf(const std::vector<const ObjectMotion*>& moving, const Cells& cells,
                      double margin_m) {
  const std::size_t n = static_cast<std::size_t>(cells.nx * cells.ny);
  CellSources s{std::vector<float>(2 * n), std::vector<float>(n, 1.0f),
                std::vector<std::uint8_t>(n, 0)};
  const FeatureGrid& grid = cells.grid;
  const Eigen::Vector2d c(0.5 * (grid.x_min + grid.x_max), 0.5 * (grid.y_min + grid.y_max));
  const Eigen::Vector2d h(0.5 * (grid.x_max - grid.x_min), 0.5 * (grid.y_max - grid.y_min));
  // Only the near cells can be inside a box: test those, read every other cell from where it is.
  const std::vector<std::uint8_t> near = NearCells(moving, cells, margin_m);
  std::vector<Box3d> moved;  // each box at its new place
  for (const ObjectMotion* m : moving) {
    moved.push_back(m->box);
    moved.back().center.head<2>() += m->shift;
  }
  for (std::int64_t iy = 0; iy < cells.ny; ++iy) {
    for (std::int64_t ix = 0; ix < cells.nx; ++ix) {
      const Eigen::Vector2d p = cells.Centre(ix, iy);
      const std::size_t i = static_cast<std::size_t>(iy * cells.nx + ix);
      Eigen::Vector2d read = p;
      if (near[i]) {
        for (const ObjectMotion* m : moving) {
          if (BevContains(m->box, p, margin_m)) {
            s.keep[i] = 0.0f, s.touched[i] = 1;
          }
        }
        for (std::size_t k = 0; k < moving.size(); ++k) {
          if (BevContains(moved[k], p, margin_m)) {
            read = p - moving[k]->shift, s.keep[i] = 1.0f, s.touched[i] = 1;
            break;
          }
        }
      }
      // grid_sample's normalised coordinates (align_corners false, as WarpToEgo).
      s.from[2 * i] = static_cast<float>((read.x() - c.x()) / h.x());
      s.from[2 * i + 1] = static_cast<float>((read.y() - c.y()) / h.y());
    }
  }
  return s;
}

}  // namespace

torch::Tensor MoveObjectCells(const torch::Tensor& features,
                              const std::vector<ObjectMotion>& motions, const FeatureGrid& grid,
                              double margin_m) {
  if (features.dim() != 3 || features.size(1) != grid.ny || features.size(2) != grid.nx) {
    throw MakeError("MoveObjectCells: expected features [C, ", grid.ny, ", ", grid.nx, "], got ",
                    features.sizes());
  }
  const std::vector<const ObjectMotion*> moving = MovingObjects(motions);
  if (moving.empty()) return features;
  const std::int64_t nx = grid.nx, ny = grid.ny;
  CellSources s = SourcesOf(moving, Cells(grid), margin_m);
  const torch::Tensor where =
      torch::from_blob(s.from.data(), {1, ny, nx, 2}, torch::kFloat32).to(features.dtype()).clone();
  const torch::Tensor mask =
      torch::from_blob(s.keep.data(), {1, ny, nx}, torch::kFloat32).to(features.dtype()).clone();
  namespace F = torch::nn::functional;
  const torch::Tensor moved = F::grid_sample(features.unsqueeze(0), where,
                                             F::GridSampleFuncOptions()
                                                 .mode(torch::kBilinear)
                                                 .padding_mode(torch::kZeros)
                                                 .align_corners(false));
  const torch::Tensor changed =
      torch::from_blob(s.touched.data(), {1, ny, nx}, torch::kUInt8).to(torch::kBool).clone();
  // Untouched cells keep their values exactly (a sample at a cell's centre rounds by ~1e-7).
  return torch::where(changed, moved.squeeze(0) * mask, features);
}

}  // namespace codiff::pipeline::fusion
