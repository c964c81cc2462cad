#include "pipeline/drive/planner.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "pipeline/drive/field_checks.h"
#include "pipeline/drive/path.h"
#include "sim/base/error.h"

namespace codiff::pipeline::drive {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

void RequirePositive(const std::string& source, const char* field, double value) {
  drive::RequirePositive(source, "planner", field, value);
}

void RequireNonNegative(const std::string& source, const char* field, double value) {
  drive::RequireNonNegative(source, "planner", field, value);
}

// A track's footprint against the path: the span of its corners' projections.
struct Footprint {
  double s_min = kInfinity, s_max = -kInfinity;
  double lateral_min = kInfinity, lateral_max = -kInfinity;
  PathProjection center;
};

Footprint Project(const Path& path, const Track& track) {
  Footprint footprint;
  footprint.center = path.Project(track.position);
  const Eigen::Vector2d forward(std::cos(track.yaw), std::sin(track.yaw));
  const Eigen::Vector2d left(-forward.y(), forward.x());
  for (const double along : {-0.5, 0.5}) {
    for (const double across : {-0.5, 0.5}) {
      const PathProjection corner = path.Project(track.position + along * track.length * forward +
                                                 across * track.width * left);
      footprint.s_min = std::min(footprint.s_min, corner.s);
      footprint.s_max = std::max(footprint.s_max, corner.s);
      footprint.lateral_min = std::min(footprint.lateral_min, corner.lateral);
      footprint.lateral_max = std::max(footprint.lateral_max, corner.lateral);
    }
  }
  return footprint;
}

// A track in the path ahead: the gap from the ego's front to its rear and its speed along the
// path.
struct InPath {
  int id = -1;
  double gap = 0.0;
  double speed = 0.0;
};

void RequireInput(const char* field, double value) {
  if (!(value > 0.0) || !std::isfinite(value)) {
    throw MakeError("planner input: '", field, "' must be positive and finite, got ", value);
  }
}

void CheckInput(const PlannerInput& input) {
  const EgoState& ego = input.ego;
  if (!ego.position.allFinite() || !std::isfinite(ego.yaw) || !std::isfinite(ego.speed) ||
      ego.speed < 0.0) {
    throw MakeError("planner input: the ego's position, yaw and speed must be finite, speed >= 0");
  }
  if (!(ego.length > 0.0) || !(ego.width > 0.0) || !std::isfinite(ego.length + ego.width)) {
    throw MakeError("planner input: the ego's length and width must be positive and finite");
  }
  RequireInput("lane_half_width", input.lane_half_width);
  RequireInput("dt", input.dt);
  if (input.desired_speed) RequireInput("desired_speed", *input.desired_speed);
  for (const ConflictPoint& c : input.conflicts) {
    if (!std::isfinite(c.s) || !c.point.allFinite()) {
      throw MakeError("planner input: a conflict point's s and point must be finite");
    }
  }
  for (const Track& t : input.tracks) {
    if (!t.position.allFinite() || !t.velocity.allFinite() || !std::isfinite(t.yaw) ||
        !(t.length > 0.0) || !(t.width > 0.0)) {
      throw MakeError("planner input: track ", t.id, " must be finite with a positive size");
    }
  }
}

// Earliest time to cover `distance` from speed v accelerating at `a` up to max(v, v_max).
double EarliestArrival(double distance, double v, double a, double v_max) {
  if (distance <= 0.0) return 0.0;
  v_max = std::max(v_max, v);
  const double t_accelerate = (v_max - v) / a;
  const double d_accelerate = 0.5 * (v + v_max) * t_accelerate;
  if (distance <= d_accelerate) return (std::sqrt(v * v + 2.0 * a * distance) - v) / a;
  return t_accelerate + (distance - d_accelerate) / v_max;
}

// When a track occupies the zone of `radius` about `point` if it keeps its velocity: {t_in,
// t_out} from now (t_out < 0: it left |t_out| ago), or nothing when it is slow or its line passes
// wide of the zone.
std::optional<std::pair<double, double>> TrackWindow(const Track& track,
                                                     const Eigen::Vector2d& point, double radius,
                                                     double min_speed) {
  const double speed = track.velocity.norm();
  if (speed < min_speed) return std::nullopt;
  const Eigen::Vector2d direction = track.velocity / speed;
  const Eigen::Vector2d to_point = point - track.position;
  const double along = to_point.dot(direction);
  const double wide = std::fabs(direction.x() * to_point.y() - direction.y() * to_point.x());
  const double reach = radius + 0.5 * track.length;
  if (wide > radius + 0.5 * track.width) return std::nullopt;
  return std::make_pair(std::max(0.0, along - reach) / speed, (along + reach) / speed);
}

}  // namespace

void PlannerConfig::Validate(const std::string& source) const {
  RequirePositive(source, "desired_speed", desired_speed);
  RequirePositive(source, "time_headway", time_headway);
  RequirePositive(source, "min_gap", min_gap);
  RequirePositive(source, "a_max", a_max);
  RequirePositive(source, "b_comfort", b_comfort);
  RequirePositive(source, "delta", delta);
  RequirePositive(source, "jerk_max", jerk_max);
  RequirePositive(source, "ttc_emergency", ttc_emergency);
  RequirePositive(source, "lookahead", lookahead);
  RequirePositive(source, "conflict_radius", conflict_radius);
  RequireNonNegative(source, "stop_margin", stop_margin);
  RequirePositive(source, "yield_horizon", yield_horizon);
  RequireNonNegative(source, "yield_margin", yield_margin);
  RequireNonNegative(source, "min_track_speed", min_track_speed);
  RequirePositive(source, "cut_in_speed", cut_in_speed);
  RequireNonNegative(source, "cut_in_horizon", cut_in_horizon);
  if (!(b_max >= b_comfort) || !std::isfinite(b_max)) {
    throw MakeError(source, ": planner field 'b_max' must be finite and >= b_comfort (", b_comfort,
                    "), got ", b_max);
  }
  if (!(emergency_decel >= b_max) || !std::isfinite(emergency_decel)) {
    throw MakeError(source, ": planner field 'emergency_decel' must be finite and >= b_max (",
                    b_max, "), got ", emergency_decel);
  }
}

namespace {

// IDM (Treiber et al. 2000); a gap of at most 0 reads as a tiny one (the bounds clamp the result).
double Idm(const PlannerConfig& c, double v, double v0, double gap, double leader_speed) {
  const double free = 1.0 - std::pow(v / v0, c.delta);
  if (!std::isfinite(gap)) return c.a_max * free;
  const double dv = v - leader_speed;
  const double desired =
      c.min_gap +
      std::max(0.0, v * c.time_headway + v * dv / (2.0 * std::sqrt(c.a_max * c.b_comfort)));
  const double ratio = desired / std::max(gap, 1e-3);
  return c.a_max * (free - ratio * ratio);
}

// Whether a track beside the path is cutting in: headed the path's way (within 45°: a car
// leaving a parking row, not one crossing a junction), moving across towards the path at
// cut_in_speed or more, and due in it (its near side within `hw` of the centre line) within
// cut_in_horizon at that lateral speed.
bool CutsIn(const Track& track, const Footprint& f, double hw, const PlannerConfig& c) {
  const Eigen::Vector2d tangent = f.center.tangent;
  const Eigen::Vector2d left(-tangent.y(), tangent.x());
  const Eigen::Vector2d heading(std::cos(track.yaw), std::sin(track.yaw));
  if (heading.dot(tangent) < std::sqrt(0.5)) return false;
  const double lateral_speed = track.velocity.dot(left);
  const double reach = std::fabs(lateral_speed) * c.cut_in_horizon;
  if (f.lateral_min >= hw) return lateral_speed <= -c.cut_in_speed && f.lateral_min - reach < hw;
  if (f.lateral_max <= -hw) return lateral_speed >= c.cut_in_speed && f.lateral_max + reach > -hw;
  return false;
}

// The in-path tracks ahead within the look-ahead (a track cutting in counts), in input order.
std::vector<InPath> TracksInPath(const PlannerInput& input, const Path& path, double ego_front,
                                 const PlannerConfig& c, std::vector<bool>* in_path) {
  std::vector<InPath> ahead;
  in_path->assign(input.tracks.size(), false);
  for (std::size_t i = 0; i < input.tracks.size(); ++i) {
    const Track& track = input.tracks[i];
    const Footprint f = Project(path, track);
    // The ego sweeps its own width even where the lane is narrower.
    const double hw = std::max(input.lane_half_width, 0.5 * input.ego.width);
    (*in_path)[i] = (f.lateral_min < hw && f.lateral_max > -hw) || CutsIn(track, f, hw, c);
    const double gap = f.s_min - ego_front;
    if (!(*in_path)[i] || f.center.s <= ego_front || gap > c.lookahead) continue;
    ahead.push_back({track.id, gap, track.velocity.dot(f.center.tangent)});
  }
  return ahead;
}

// The yield rule at one conflict point (planner.h): the first track not in the path whose time
// window in the zone, widened by yield_margin, overlaps the ego's; -1 if none. The ego's window
// starts at its earliest arrival, so once it goes, it cannot arrive sooner than it judged.
int YieldTo(const PlannerConfig& c, const PlannerInput& input, const std::vector<bool>& in_path,
            const ConflictPoint& conflict, double ego_front, double v0) {
  const double v = input.ego.speed;
  const double t_in = EarliestArrival(conflict.s - c.conflict_radius - ego_front, v, c.a_max, v0);
  const double leave = conflict.s + c.conflict_radius + input.ego.length - ego_front;
  const double t_out = v > 1e-3 ? leave / v : kInfinity;
  for (std::size_t i = 0; i < input.tracks.size(); ++i) {
    if (in_path[i]) continue;
    const auto window =
        TrackWindow(input.tracks[i], conflict.point, c.conflict_radius, c.min_track_speed);
    if (!window || window->first > c.yield_horizon) continue;
    const bool overlap =
        window->first - c.yield_margin < t_out && t_in < window->second + c.yield_margin;
    if (overlap) return input.tracks[i].id;
  }
  return -1;
}

// The track ahead with the least time to collision below `ttc_emergency`, or nullptr.
const InPath* EmergencyThreat(const std::vector<InPath>& ahead, double v, double ttc_emergency) {
  const InPath* threat = nullptr;
  double worst_ttc = ttc_emergency;
  for (const InPath& track : ahead) {
    const double closing = v - track.speed;
    const double ttc = closing > 0.0 ? std::max(track.gap, 0.0) / closing : kInfinity;
    if (ttc < worst_ttc) {
      worst_ttc = ttc;
      threat = &track;
    }
  }
  return threat;
}

}  // namespace

Planner::Planner(PlannerConfig config) : config_(std::move(config)) {
  config_.Validate("planner config");
}

PlannerCommand Planner::Plan(const PlannerInput& input) {
  CheckInput(input);
  const PlannerConfig& c = config_;
  const Path path(input.path, "planner input");
  const EgoState& e = input.ego;
  const Eigen::Vector2d forward(std::cos(e.yaw), std::sin(e.yaw));
  const double front = path.Project(e.position + 0.5 * e.length * forward).s;
  const double v = e.speed;
  const double v0 = input.desired_speed.value_or(c.desired_speed);

  PlannerCommand command;
  double a = Idm(c, v, v0, kInfinity, 0.0);
  std::vector<bool> in_path;
  const std::vector<InPath> ahead = TracksInPath(input, path, front, c, &in_path);
  // Every track in the path is a leader: a stopped car seen through a partner beyond the truck
  // the ego follows brakes it before the truck leaves the lane.
  for (const InPath& leader : ahead) {
    const double follow = Idm(c, v, v0, leader.gap, leader.speed);
    if (follow < a) {
      a = follow;
      command.reason = PlanReason::kFollow;
      command.track_id = leader.id;
    }
  }
  for (const ConflictPoint& conflict : input.conflicts) {
    const double zone = conflict.s - c.conflict_radius - front;
    if (zone <= 0.0 || zone > c.lookahead) continue;
    const int id = YieldTo(c, input, in_path, conflict, front, v0);
    if (id < 0) continue;
    const double stop = Idm(c, v, v0, zone - c.stop_margin, 0.0);
    if (stop < a) {
      a = stop;
      command.reason = PlanReason::kYield;
      command.track_id = id;
    }
  }
  a = std::clamp(a, previous_acceleration_ - c.jerk_max * input.dt,
                 previous_acceleration_ + c.jerk_max * input.dt);
  a = std::clamp(a, -c.b_max, c.a_max);

  if (const InPath* threat = EmergencyThreat(ahead, v, c.ttc_emergency)) {
    a = -c.emergency_decel;
    command.reason = PlanReason::kEmergency;
    command.track_id = threat->id;
  }
  command.acceleration = std::max(a, -v / input.dt);
  command.speed = std::max(0.0, v + command.acceleration * input.dt);
  previous_acceleration_ = command.acceleration;
  return command;
}

}  // namespace codiff::pipeline::drive
