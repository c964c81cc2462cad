#include "pipeline/fusion/warp.h"

#include "sim/error.h"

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

}  // namespace codiff::pipeline::fusion
