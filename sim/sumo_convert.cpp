#include "sim/sumo_convert.h"

#include <cmath>

namespace codiff::sim {

double WrapAngle(double radians) {
  double wrapped = std::remainder(radians, 2.0 * M_PI);  // in [-pi, pi]
  if (wrapped <= -M_PI) wrapped += 2.0 * M_PI;
  return wrapped;
}

double YawFromCompassDegrees(double compass_degrees) {
  return WrapAngle((90.0 - compass_degrees) * M_PI / 180.0);
}

Eigen::Vector3d BoxCenterFromFrontBumper(const Eigen::Vector3d& front_bumper_on_ground, double yaw,
                                         double length, double height) {
  const Eigen::Vector3d heading(std::cos(yaw), std::sin(yaw), 0.0);
  return front_bumper_on_ground - 0.5 * length * heading + Eigen::Vector3d(0, 0, 0.5 * height);
}

}  // namespace codiff::sim
