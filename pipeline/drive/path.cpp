#include "pipeline/drive/path.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "sim/base/error.h"

namespace codiff::pipeline::drive {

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

}  // namespace codiff::pipeline::drive
