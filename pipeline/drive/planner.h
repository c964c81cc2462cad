#pragma once
// The ego's longitudinal planner for a closed loop: the tracker's confirmed tracks (tracker.h) and
// the ego's path ahead in, an acceleration and the next step's speed out, with the rule and the
// track that decided them. Deterministic: the same inputs in the same order give the same outputs,
// bit for bit. Planar world frame; metres, seconds, radians.
//
// Each tick takes the lowest of these accelerations:
//   cruise     free road: IDM's a_max [1 - (v / v0)^δ] (Treiber, Hennecke & Helbing 2000,
//              "Congested traffic states in empirical observations and microscopic simulations")
//   follow     IDM on each track in the path within the look-ahead, the lowest taken (a car
//              seen beyond the one the ego follows counts too):
//              a_max [1 - (v / v0)^δ - (s* / s)²], s* = s0 + max(0, v T + v Δv / (2 √(a_max b))),
//              s the gap from the ego's front to the track's rear along the path, Δv = v - v_l,
//              v_l the track's velocity along the path. A track is in the path when its footprint
//              projected onto the path reaches within the lane's half-width (or the ego's, if
//              wider) of the centre line, and ahead when its centre is past the ego's front (nearer
//              is beside the ego, or the ego itself if perception reports it). A track beside
//              the path cuts in, and counts as in it, when it is headed the path's way (within
//              45°; a car crossing a junction is the yield rule's) and moves
//              across towards it at cut_in_speed or more, so that at that lateral speed its near
//              side would be within the half-width in cut_in_horizon (constant velocity).
//   yield      a conflict point (where the path crosses another lane) becomes a stopped obstacle
//              at a stop line stop_margin before its zone (a disk of conflict_radius about the
//              point) when a track not in the path would be in the zone while the ego could be.
//              The track's window runs from its front reaching the zone to its rear leaving it:
//              its distances along its velocity over its speed (negative once it has left). The
//              ego's runs from its earliest arrival (accelerating at a_max up to v0) to its rear
//              leaving the zone at its present speed. The ego yields when the track's window,
//              widened by yield_margin on both sides, overlaps the ego's and the track enters
//              within yield_horizon (so both are due soon). Tracks slower than min_track_speed
//              (waiting) or whose line passes wide of the zone are ignored. As the ego's window
//              opens at its earliest arrival, once it goes it enters at least yield_margin after
//              the track has left (if the track keeps its velocity). Only zones within the
//              look-ahead that the ego's front has not reached count.
//   emergency  when the time to collision (gap over closing speed) with a track in the path ahead
//              falls below ttc_emergency: -emergency_decel at once.
// Otherwise the acceleration changes by at most jerk_max·dt per tick and stays in
// [-b_max, a_max] (the bounds win: leaving an emergency returns to -b_max at once). The speed
// command is v + a·dt, never below 0 (at a standstill the acceleration is cut to -v/dt).

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/drive/path.h"
#include "pipeline/drive/tracker.h"
#include "sim/base/config_io.h"

namespace codiff::pipeline::drive {

/// Which rule decided a command; named cruise | follow | yield | emergency.
enum class PlanReason { kCruise, kFollow, kYield, kEmergency };

struct EgoState {
  Eigen::Vector2d position{0.0, 0.0};  ///< m: the centre of its footprint
  double yaw = 0.0;                    ///< rad
  double speed = 0.0;                  ///< m/s, >= 0
  double length = 4.5;                 ///< m
  double width = 1.8;                  ///< m
};

struct PlannerInput {
  EgoState ego;
  /// The route's lane centre lines ahead, from the ego onward (path.h).
  std::vector<Eigen::Vector2d> path;
  double lane_half_width = 1.6;  ///< m
  std::vector<ConflictPoint> conflicts;
  std::vector<Track> tracks;            ///< the tracker's confirmed tracks
  double dt = 0.1;                      ///< s: the step the command is for
  std::optional<double> desired_speed;  ///< v0 for this tick (a speed limit); the config's if unset
};

struct PlannerCommand {
  double acceleration = 0.0;  ///< m/s² over the next dt
  double speed = 0.0;         ///< m/s: max(0, v + a·dt), the speed to reach at the next step
  PlanReason reason = PlanReason::kCruise;
  int track_id = -1;  ///< the track that decided it (follow, yield, emergency), else -1
};

/// Defaults assume a passenger car, SUMO's passenger class: accel 2.6, decel 4.5 (IDM's
/// comfortable b), emergencyDecel 9.0 m/s².
struct PlannerConfig {
  double desired_speed = 13.89;  ///< v0, m/s (50 km/h, an urban limit)
  double time_headway = 1.5;     ///< T, s (Treiber et al. 2000 use 1.6)
  double min_gap = 2.0;          ///< s0, m (the same paper's)
  double a_max = 2.6;            ///< m/s²
  double b_comfort = 4.5;        ///< IDM's b, m/s²
  double delta = 4.0;            ///< IDM's acceleration exponent δ
  /// m/s²: the hardest non-emergency braking; the room above b is IDM's for critical situations
  /// before the emergency rule takes over.
  double b_max = 6.0;
  double emergency_decel = 9.0;  ///< m/s²
  double jerk_max = 5.0;         ///< m/s³: |Δa| / dt outside an emergency
  double ttc_emergency = 1.0;    ///< s
  double lookahead = 100.0;      ///< m: leaders and conflict points farther are not considered
  double conflict_radius = 2.5;  ///< m: a conflict zone's radius about its point
  double stop_margin = 1.0;      ///< m: the stop line's distance before the zone
  double yield_horizon = 5.0;    ///< s: a track entering a zone later than this is not yielded to
  double yield_margin = 1.0;     ///< s: the track's window's widening on both sides
  double min_track_speed = 0.5;  ///< m/s: slower tracks are waiting, not crossing
  /// m/s: the least lateral speed towards the path of a track cutting in (SUMO's 2 s lane
  /// change of a 3.2 m lane is 1.6 m/s; a parked car's tracked jitter stays well under 0.8)
  double cut_in_speed = 0.8;
  double cut_in_horizon = 1.0;  ///< s: how far ahead a cut-in is foreseen (0: only once in)

  /// @throws codiff::Error naming `source` and the offending field.
  void Validate(const std::string& source) const;
};

class Planner {
 public:
  /// @throws codiff::Error on an invalid config.
  explicit Planner(PlannerConfig config = {});

  /// One tick. Remembers the acceleration for the jerk limit of the next.
  /// @throws codiff::Error for a non-finite or out-of-range input (dt <= 0, a negative speed, a
  /// non-positive size or half-width, a path of fewer than two distinct points, ...).
  PlannerCommand Plan(const PlannerInput& input);
  /// Forgets the previous acceleration (the next tick starts from 0).
  void Reset() { previous_acceleration_ = 0.0; }
  const PlannerConfig& config() const { return config_; }

 private:
  PlannerConfig config_;
  double previous_acceleration_ = 0.0;
};

}  // namespace codiff::pipeline::drive

template <>
struct codiff::config::EnumTable<codiff::pipeline::drive::PlanReason> {
  using Reason = codiff::pipeline::drive::PlanReason;
  static constexpr std::array<std::pair<Reason, const char*>, 4> kNames{
      {{Reason::kCruise, "cruise"},
       {Reason::kFollow, "follow"},
       {Reason::kYield, "yield"},
       {Reason::kEmergency, "emergency"}}};
};
