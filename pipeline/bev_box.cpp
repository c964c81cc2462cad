#include "pipeline/bev_box.h"

#include <Eigen/Geometry>
#include <cmath>

namespace codiff::pipeline {

std::array<Eigen::Vector2d, 4> BevCorners(const Box3d& box) {
  const double c = std::cos(box.yaw), s = std::sin(box.yaw);
  const Eigen::Vector2d along(c * box.size.x() / 2, s * box.size.x() / 2);
  const Eigen::Vector2d across(-s * box.size.y() / 2, c * box.size.y() / 2);
  const Eigen::Vector2d centre = box.center.head<2>();
  return {centre + along + across, centre - along + across, centre - along - across,
          centre + along - across};
}

double PolygonArea(const std::vector<Eigen::Vector2d>& polygon) {
  double twice = 0.0;
  for (std::size_t i = 0; i < polygon.size(); ++i) {
    const Eigen::Vector2d& p = polygon[i];
    const Eigen::Vector2d& q = polygon[(i + 1) % polygon.size()];
    twice += p.x() * q.y() - p.y() * q.x();
  }
  return 0.5 * twice;
}

double BevIntersectionArea(const Box3d& a, const Box3d& b) {
  // Sutherland–Hodgman: clip a's rectangle by each edge of b's (both convex, counter-clockwise).
  const auto ca = BevCorners(a);
  const auto cb = BevCorners(b);
  std::vector<Eigen::Vector2d> polygon(ca.begin(), ca.end());
  std::vector<Eigen::Vector2d> next;
  for (int e = 0; e < 4 && !polygon.empty(); ++e) {
    const Eigen::Vector2d& p = cb[e];
    const Eigen::Vector2d edge = cb[(e + 1) % 4] - p;
    // > 0: left of the edge, i.e. inside.
    auto side = [&](const Eigen::Vector2d& v) {
      return edge.x() * (v.y() - p.y()) - edge.y() * (v.x() - p.x());
    };
    next.clear();
    for (std::size_t i = 0; i < polygon.size(); ++i) {
      const Eigen::Vector2d& u = polygon[i];
      const Eigen::Vector2d& v = polygon[(i + 1) % polygon.size()];
      const double su = side(u), sv = side(v);
      if (su >= 0) next.push_back(u);
      if ((su >= 0) != (sv >= 0)) next.emplace_back(u + (v - u) * (su / (su - sv)));
    }
    polygon.swap(next);
  }
  return polygon.size() < 3 ? 0.0 : std::fabs(PolygonArea(polygon));
}

bool BevContains(const Box3d& box, const Eigen::Vector2d& point, double margin) {
  const Eigen::Vector2d local = Eigen::Rotation2Dd(-box.yaw) * (point - box.center.head<2>());
  return std::abs(local.x()) <= 0.5 * box.size.x() + margin &&
         std::abs(local.y()) <= 0.5 * box.size.y() + margin;
}

double BevIou(const Box3d& a, const Box3d& b) {
  const double area_a = a.size.x() * a.size.y();
  const double area_b = b.size.x() * b.size.y();
  if (area_a <= 0 || area_b <= 0) return 0.0;
  // Far apart: no overlap (cheap reject before clipping).
  const double reach =
      0.5 * (std::hypot(a.size.x(), a.size.y()) + std::hypot(b.size.x(), b.size.y()));
  if ((a.center.head<2>() - b.center.head<2>()).squaredNorm() > reach * reach) return 0.0;
  const double inter = BevIntersectionArea(a, b);
  return inter / (area_a + area_b - inter);
}

}  // namespace codiff::pipeline
