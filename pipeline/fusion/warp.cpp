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

torch::Tensor MoveObjectCells(const torch::Tensor& features,
                              const std::vector<ObjectMotion>& motions, const FeatureGrid& grid,
                              double margin_m) {
  if (features.dim() != 3 || features.size(1) != grid.ny || features.size(2) != grid.nx) {
    throw MakeError("MoveObjectCells: expected features [C, ", grid.ny, ", ", grid.nx, "], got ",
                    features.sizes());
  }
  std::vector<const ObjectMotion*> moving;
  for (const ObjectMotion& m : motions) {
    if (m.shift.squaredNorm() > 0 && m.shift.allFinite() && m.box.center.allFinite() &&
        m.box.size.allFinite()) {
      moving.push_back(&m);
    }
  }
  if (moving.empty()) return features;
  const std::int64_t nx = grid.nx, ny = grid.ny;
  const double cell_x = (grid.x_max - grid.x_min) / nx, cell_y = (grid.y_max - grid.y_min) / ny;
  const auto centre = [&](std::int64_t ix, std::int64_t iy) {
    return Eigen::Vector2d(grid.x_min + (ix + 0.5) * cell_x, grid.y_min + (iy + 0.5) * cell_y);
  };
  const auto inside = [margin_m](const Box3d& box, const Eigen::Vector2d& at,
                                 const Eigen::Vector2d& p) {
    const Eigen::Vector2d local = Eigen::Rotation2Dd(-box.yaw) * (p - at);
    return std::abs(local.x()) <= 0.5 * box.size.x() + margin_m &&
           std::abs(local.y()) <= 0.5 * box.size.y() + margin_m;
  };
  // Where each cell reads from (metres) and whether it keeps anything: cleared where an object
  // was, then filled from its old place where it is now.
  std::vector<float> from(static_cast<std::size_t>(nx * ny * 2));
  std::vector<float> keep(static_cast<std::size_t>(nx * ny), 1.0f);
  std::vector<std::uint8_t> touched(static_cast<std::size_t>(nx * ny), 0);
  const Eigen::Vector2d c(0.5 * (grid.x_min + grid.x_max), 0.5 * (grid.y_min + grid.y_max));
  const Eigen::Vector2d h(0.5 * (grid.x_max - grid.x_min), 0.5 * (grid.y_max - grid.y_min));
  // Only cells within the circumcircle of a box grown by the margin, about its old or new
  // centre, can be inside it: test those, read every other cell from where it is.
  std::vector<std::uint8_t> near(static_cast<std::size_t>(nx * ny), 0);
  for (const ObjectMotion* m : moving) {
    const double r = std::hypot(0.5 * m->box.size.x() + margin_m, 0.5 * m->box.size.y() + margin_m);
    for (const Eigen::Vector2d& at : {Eigen::Vector2d(m->box.center.head<2>()),
                                      Eigen::Vector2d(m->box.center.head<2>() + m->shift)}) {
      const auto first = [](double v, std::int64_t n) {
        return static_cast<std::int64_t>(std::clamp(std::floor(v), 0.0, static_cast<double>(n)));
      };
      const std::int64_t x0 = first((at.x() - r - grid.x_min) / cell_x, nx);
      const std::int64_t x1 = first((at.x() + r - grid.x_min) / cell_x + 1, nx);
      const std::int64_t y0 = first((at.y() - r - grid.y_min) / cell_y, ny);
      const std::int64_t y1 = first((at.y() + r - grid.y_min) / cell_y + 1, ny);
      for (std::int64_t iy = y0; iy < y1; ++iy) {
        std::fill(near.begin() + iy * nx + x0, near.begin() + iy * nx + x1, std::uint8_t{1});
      }
    }
  }
  for (std::int64_t iy = 0; iy < ny; ++iy) {
    for (std::int64_t ix = 0; ix < nx; ++ix) {
      const Eigen::Vector2d p = centre(ix, iy);
      const std::size_t i = static_cast<std::size_t>(iy * nx + ix);
      Eigen::Vector2d read = p;
      if (near[i]) {
        for (const ObjectMotion* m : moving) {
          if (inside(m->box, m->box.center.head<2>(), p)) keep[i] = 0.0f, touched[i] = 1;
        }
        for (const ObjectMotion* m : moving) {
          if (inside(m->box, m->box.center.head<2>() + m->shift, p)) {
            read = p - m->shift, keep[i] = 1.0f, touched[i] = 1;
            break;
          }
        }
      }
      // grid_sample's normalised coordinates (align_corners false, as WarpToEgo).
      from[2 * i] = static_cast<float>((read.x() - c.x()) / h.x());
      from[2 * i + 1] = static_cast<float>((read.y() - c.y()) / h.y());
    }
  }
  const torch::Tensor where =
      torch::from_blob(from.data(), {1, ny, nx, 2}, torch::kFloat32).to(features.dtype()).clone();
  const torch::Tensor mask =
      torch::from_blob(keep.data(), {1, ny, nx}, torch::kFloat32).to(features.dtype()).clone();
  namespace F = torch::nn::functional;
  const torch::Tensor moved = F::grid_sample(features.unsqueeze(0), where,
                                             F::GridSampleFuncOptions()
                                                 .mode(torch::kBilinear)
                                                 .padding_mode(torch::kZeros)
                                                 .align_corners(false));
  const torch::Tensor changed =
      torch::from_blob(touched.data(), {1, ny, nx}, torch::kUInt8).to(torch::kBool).clone();
  // Untouched cells keep their values exactly (a sample at a cell's centre rounds by ~1e-7).
  return torch::where(changed, moved.squeeze(0) * mask, features);
}

}  // namespace codiff::pipeline::fusion
