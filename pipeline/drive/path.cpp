#include "pipeline/drive/path.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "sim/base/error.h"

namespace codiff::pipeline::drive {

namespace {

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// Where segment p + t·r (t in [0, 1]) meets q + u·d (u in [0, 1]); none when they are parallel.
std::optional<Eigen::Vector2d> Intersect(const Eigen::Vector2d& p, const Eigen::Vector2d& r,
                                         const Eigen::Vector2d& q, const Eigen::Vector2d& d) {
  const double denominator = Cross(r, d);
  if (std::abs(denominator) < 1e-9 * r.norm() * d.norm()) return std::nullopt;
  const double t = Cross(q - p, d) / denominator;
  const double u = Cross(q - p, r) / denominator;
  if (t < 0 || t > 1 || u < 0 || u > 1) return std::nullopt;
  return p + t * r;
}

// The junction's reach about its centre: its outline's farthest corner (SUMO's junction
// shapes cover their internal lanes), or a default for one without a shape.
double Reach(const sim::JunctionGeometry& j) {
  double reach = 0;
  for (const Eigen::Vector2d& corner : j.outline)
    reach = std::max(reach, (corner - j.center).norm());
  return reach > 0 ? reach : 15.0;
}

// The crossings of one lane's straight continuation through `j` with the path.
void AddCrossings(const Path& path, const sim::LaneGeometry& lane, const sim::JunctionGeometry& j,
                  double reach, std::vector<ConflictPoint>* out) {
  const Eigen::Vector2d end = lane.centerline.back();
  const Eigen::Vector2d direction =
      (end - lane.centerline[lane.centerline.size() - 2]).normalized();
  // A lane entering j ends at its border, heading in; the ego's own lane is the path itself.
  if ((end - j.center).norm() > reach + 1.0 || direction.dot(j.center - end) <= 0) return;
  if (std::abs(path.Project(end).lateral) < 0.5) return;
  const Eigen::Vector2d ray = 2.0 * reach * direction;
  const std::vector<Eigen::Vector2d>& points = path.points();
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    const auto hit = Intersect(points[i], points[i + 1] - points[i], end, ray);
    if (hit) out->push_back({path.Project(*hit).s, *hit});
  }
}

}  // namespace

Path::Path(const std::vector<Eigen::Vector2d>& points, const std::string& source) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite()) throw MakeError(source, ": path point ", i, " is not finite");
    if (!points_.empty() && points[i] == points_.back()) continue;
    cumulative_.push_back(
        points_.empty() ? 0.0 : cumulative_.back() + (points[i] - points_.back()).norm());
    points_.push_back(points[i]);
  }
  if (points_.size() < 2) {
    throw MakeError(source, ": the path needs at least two distinct points, got ", points_.size());
  }
}

PathProjection Path::Project(const Eigen::Vector2d& point) const {
  PathProjection best;
  double best_distance2 = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i + 1 < points_.size(); ++i) {
    const Eigen::Vector2d segment = points_[i + 1] - points_[i];
    const double length = cumulative_[i + 1] - cumulative_[i];
    const Eigen::Vector2d tangent = segment / length;
    const double along = std::clamp((point - points_[i]).dot(tangent), 0.0, length);
    const Eigen::Vector2d offset = point - (points_[i] + along * tangent);
    const double distance2 = offset.squaredNorm();
    if (distance2 < best_distance2) {
      best_distance2 = distance2;
      const double cross = tangent.x() * offset.y() - tangent.y() * offset.x();
      best.s = cumulative_[i] + along;
      best.lateral = std::copysign(std::sqrt(distance2), cross);
      best.tangent = tangent;
    }
  }
  return best;
}

std::vector<Eigen::Vector2d> Path::Between(double from, double to) const {
  from = std::clamp(from, 0.0, length());
  to = std::clamp(to, from, length());
  const auto at = [this](double s) {
    const std::size_t i = std::min<std::size_t>(
        std::upper_bound(cumulative_.begin(), cumulative_.end(), s) - cumulative_.begin(),
        cumulative_.size() - 1);
    const double t = (s - cumulative_[i - 1]) / (cumulative_[i] - cumulative_[i - 1]);
    return Eigen::Vector2d(points_[i - 1] + t * (points_[i] - points_[i - 1]));
  };
  std::vector<Eigen::Vector2d> out{at(from)};
  for (std::size_t i = 0; i < points_.size(); ++i) {
    if (cumulative_[i] > from && cumulative_[i] < to) out.push_back(points_[i]);
  }
  out.push_back(at(to));
  return out;
}

std::vector<ConflictPoint> JunctionConflicts(const Path& path, const sim::RoadGeometry& roads) {
  std::vector<ConflictPoint> out;
  for (const sim::JunctionGeometry& j : roads.junctions) {
    const double reach = Reach(j);
    if (std::abs(path.Project(j.center).lateral) > reach) continue;
    for (const sim::LaneGeometry& lane : roads.lanes) {
      if (!lane.sidewalk && lane.centerline.size() >= 2) AddCrossings(path, lane, j, reach, &out);
    }
  }
  std::sort(out.begin(), out.end(),
            [](const ConflictPoint& a, const ConflictPoint& b) { return a.s < b.s; });
  return out;
}

}  // namespace codiff::pipeline::drive
