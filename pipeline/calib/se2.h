#pragma once
// Planar rigid transforms (SE(2)) for the pose calibration: the 3-DoF pose ξ = (x, y, θ) of the
// paper's §3.2, its 3×3 homogeneous matrix T, composition, inverse and the relative pose.
// Names follow the frame convention X_A_B = pose of frame B expressed in frame A, so
// X_A_C = Compose(X_A_B, X_B_C) and X_B_C = Between(X_A_B, X_A_C).

#include <Eigen/Core>
#include <cmath>

#include "pipeline/bev_box.h"
#include "sim/world_state.h"

namespace codiff::pipeline::calib {

/// A pose on the plane: translation in metres, heading θ in radians (counter-clockwise).
struct Pose2d {
  double x = 0.0;
  double y = 0.0;
  double theta = 0.0;
};

/// The angle wrapped to (-π, π].
inline double WrapAngle(double angle) {
  double wrapped = std::remainder(angle, 2.0 * M_PI);  // [-π, π]
  if (wrapped <= -M_PI) wrapped += 2.0 * M_PI;
  return wrapped;
}

/// X_A_C = X_A_B ∘ X_B_C.
inline Pose2d Compose(const Pose2d& a_b, const Pose2d& b_c) {
  const double c = std::cos(a_b.theta), s = std::sin(a_b.theta);
  return {a_b.x + c * b_c.x - s * b_c.y, a_b.y + s * b_c.x + c * b_c.y,
          WrapAngle(a_b.theta + b_c.theta)};
}

/// X_B_A from X_A_B.
inline Pose2d Inverse(const Pose2d& a_b) {
  const double c = std::cos(a_b.theta), s = std::sin(a_b.theta);
  return {-c * a_b.x - s * a_b.y, s * a_b.x - c * a_b.y, WrapAngle(-a_b.theta)};
}

/// X_B_C = X_A_B⁻¹ ∘ X_A_C: the pose of C seen from B.
inline Pose2d Between(const Pose2d& a_b, const Pose2d& a_c) { return Compose(Inverse(a_b), a_c); }

/// The homogeneous matrix [R t; 0 1] of a pose.
inline Eigen::Matrix3d ToMatrix(const Pose2d& pose) {
  const double c = std::cos(pose.theta), s = std::sin(pose.theta);
  Eigen::Matrix3d m;
  m << c, -s, pose.x, s, c, pose.y, 0.0, 0.0, 1.0;
  return m;
}

/// The BEV pose (centre x, y and yaw) of a box; height, size and z are dropped.
inline Pose2d BoxPose(const Box3d& box) { return {box.center.x(), box.center.y(), box.yaw}; }

/// The planar part of a 3D planar pose (x, y, yaw); z is dropped.
inline Pose2d FromPlanarPose(const sim::PlanarPose& pose) {
  return {pose.position.x(), pose.position.y(), pose.yaw};
}

/// A planar pose with this (x, y, yaw) and the height `z`.
inline sim::PlanarPose ToPlanarPose(const Pose2d& pose, double z) {
  sim::PlanarPose out;
  out.position = {pose.x, pose.y, z};
  out.yaw = WrapAngle(pose.theta);
  return out;
}

/// Euclidean distance between the translations of two poses (m).
inline double Distance(const Pose2d& a, const Pose2d& b) {
  return std::hypot(a.x - b.x, a.y - b.y);
}

}  // namespace codiff::pipeline::calib
