#pragma once
// The one residual of the SE(2) agent–object pose graph (paper §3.2, Eq. 9–11).
//
// Frames. E is the ego's LiDAR frame, in which every node lives. A node is a pose X_E_N stored as
// a parameter block [x, y, θ] (m, m, rad): an agent node N = L_j is agent j's LiDAR frame, an
// object node N = O_k the box frame of object k (x along its length, yaw = θ).
//
// Measurements. Both kinds of edge measure the pose of a node B seen from a node A, Z_A_B:
//   - an observation edge (Eq. 9, 10): A = L_j, B = O_k, Z = the box j detected, in j's LiDAR
//     frame (x forward, y left), with the detector's variances (σx², σy², σθ²) in that frame;
//   - an agent prior (Eq. 11): A = L_0 (the ego), B = L_j, Z = X_L0_Lj computed from the received
//     (noisy) poses, with the configured prior sigmas.
//
// Residual. With R_A = R(θ_A), the prediction X_A_B = X_E_A⁻¹ X_E_B has translation
// R_Aᵀ (t_B − t_A) and angle θ_B − θ_A, and
//   r = diag(1/σx, 1/σy, 1/σθ) · [ R_Aᵀ (t_B − t_A) − t_Z ;  wrap(θ_B − θ_A − θ_Z) ].
// The translation error is expressed in A's frame — the frame in which the detector's variances
// are defined — rather than in the box frame of the paper's T_ip⁻¹ E_i⁻¹ X_k. The two differ by
// a rotation of the translation error, so they agree whenever σx = σy; this form lets an
// anisotropic detector variance apply without rotating it. wrap() is atan2(sin, cos): smooth,
// derivative 1, and free of the branch that a remainder would put into the Jacobian.
//
// Half the squared norm of r is −log of a Gaussian likelihood: the e^T Ω e of Eq. 12 with
// Ω = diag(σx⁻², σy⁻², σθ⁻²).

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <cmath>

#include "pipeline/calib/se2.h"

namespace codiff::pipeline::calib {

class RelativePose2dError {
 public:
  /// `measurement` = Z_A_B; `sqrt_information` = (1/σx, 1/σy, 1/σθ) in A's frame.
  RelativePose2dError(const Pose2d& measurement, const Eigen::Vector3d& sqrt_information)
      : measurement_(measurement), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* const e_a, const T* const e_b, T* residual) const {
    using std::atan2, std::cos, std::sin;
    const T cos_a = cos(e_a[2]);
    const T sin_a = sin(e_a[2]);
    const T dx = e_b[0] - e_a[0];
    const T dy = e_b[1] - e_a[1];
    const T angle = e_b[2] - e_a[2] - static_cast<T>(measurement_.theta);
    residual[0] = static_cast<T>(sqrt_information_.x()) *
                  (cos_a * dx + sin_a * dy - static_cast<T>(measurement_.x));
    residual[1] = static_cast<T>(sqrt_information_.y()) *
                  (-sin_a * dx + cos_a * dy - static_cast<T>(measurement_.y));
    residual[2] = static_cast<T>(sqrt_information_.z()) * atan2(sin(angle), cos(angle));
    return true;
  }

  /// An auto-differentiated cost with residual 3 over the blocks (X_E_A, X_E_B), 3 doubles each.
  static ceres::CostFunction* Create(const Pose2d& measurement,
                                     const Eigen::Vector3d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<RelativePose2dError, 3, 3, 3>(
        new RelativePose2dError(measurement, sqrt_information));
  }

 private:
  Pose2d measurement_;
  Eigen::Vector3d sqrt_information_;
};

}  // namespace codiff::pipeline::calib
