#pragma once
// The ego's path ahead as the planner sees it (planner.h): a polyline of the route's lane centre
// lines in the world frame, from the ego onward, with arc length s along it and a signed lateral
// offset from it (left positive). Its extent is the planner's horizon: a point projects onto the
// nearest point of the polyline itself, so one past either end is measured from that end.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "sim/road_geometry.h"

namespace codiff::pipeline::drive {

/// Where the path crosses another lane (a junction's conflict).
struct ConflictPoint {
  double s = 0.0;                   ///< m: arc length along the path (from its first point)
  Eigen::Vector2d point{0.0, 0.0};  ///< the crossing in the world frame
};

/// Where a world point lies relative to the path.
struct PathProjection {
  double s = 0.0;                     ///< m: arc length of its nearest point on the path
  double lateral = 0.0;               ///< m: signed distance to that point (left of travel +)
  Eigen::Vector2d tangent{1.0, 0.0};  ///< unit direction of travel there
};

class Path {
 public:
  /// Consecutive repeated points (zero-length segments, as joined lane shapes have) are dropped.
  /// @throws codiff::Error naming `source` if a point is not finite or the path has no length.
  Path(const std::vector<Eigen::Vector2d>& points, const std::string& source);

  /// The nearest point over all segments (the first of equally near ones).
  PathProjection Project(const Eigen::Vector2d& point) const;
  double length() const { return cumulative_.back(); }
  /// The polyline from arc length `from` to `to` (clamped to the path), its ends interpolated.
  std::vector<Eigen::Vector2d> Between(double from, double to) const;
  const std::vector<Eigen::Vector2d>& points() const { return points_; }

 private:
  std::vector<Eigen::Vector2d> points_;
  std::vector<double> cumulative_;  ///< arc length at each point; [0] = 0
};

/// Where `path` crosses other traffic's way through the junctions it passes: each lane that
/// enters such a junction (but the ego's own) continued straight from its end across the
/// junction, cut with the path; ordered by s. Straight continuations are exact for through
/// traffic, the foes of the typologies (sim/typology.h); a turning foe's conflict is near one.
std::vector<ConflictPoint> JunctionConflicts(const Path& path, const sim::RoadGeometry& roads);

}  // namespace codiff::pipeline::drive
