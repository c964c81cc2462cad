#pragma once
// Boxes in the bird's-eye view and their rotated IoU, computed exactly (convex polygon clipping
// in double precision) rather than through OpenCV's float rotatedRectangleIntersection.

#include <Eigen/Core>
#include <array>
#include <vector>

namespace codiff::pipeline {

/// A 3D box as detectors and the evaluator see it; BEV IoU uses x, y, length, width and yaw.
struct Box3d {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  ///< m
  Eigen::Vector3d size = Eigen::Vector3d::Zero();    ///< length (along yaw), width, height
  double yaw = 0.0;                                  ///< rad
};

/// The four BEV corners, counter-clockwise.
std::array<Eigen::Vector2d, 4> BevCorners(const Box3d& box);

/// Whether `point` lies in the box's BEV rectangle grown by `margin` (m) on every side.
bool BevContains(const Box3d& box, const Eigen::Vector2d& point, double margin = 0.0);

/// Area of the intersection of two boxes' BEV rectangles (m²).
double BevIntersectionArea(const Box3d& a, const Box3d& b);

/// Intersection over union of the BEV rectangles, in [0, 1] (0 for degenerate boxes).
double BevIou(const Box3d& a, const Box3d& b);

/// Area of a simple polygon (shoelace; positive when counter-clockwise).
double PolygonArea(const std::vector<Eigen::Vector2d>& polygon);

}  // namespace codiff::pipeline
