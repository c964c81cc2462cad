#pragma once
// SUMO's conventions -> the world frame W, in one place.
// SUMO reports a vehicle's front-bumper centre and a compass angle (degrees, 0 = north, clockwise).

#include <Eigen/Core>

namespace codiff::sim {

/// Compass degrees (0 = north, clockwise) -> math yaw in radians (0 = east, counter-clockwise),
/// wrapped to (-pi, pi].
double YawFromCompassDegrees(double compass_degrees);

/// Wraps an angle to (-pi, pi].
double WrapAngle(double radians);

/// Box centre from SUMO's front-bumper position: centre = front - (length / 2) * heading, with the
/// ground height of `front` raised by height / 2.
Eigen::Vector3d BoxCenterFromFrontBumper(const Eigen::Vector3d& front_bumper_on_ground, double yaw,
                                         double length, double height);

}  // namespace codiff::sim
