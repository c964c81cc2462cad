#pragma once
// One closed-loop episode (codiff drive): a scene's traffic (sim/typology.h) and LiDAR tick by
// tick; a perception source says what the ego sees; the tracker (tracker.h) and the planner
// (planner.h) turn it into the ego's speed, which SUMO drives; SUMO counts the collisions.
//
//   each tick:  SUMO step (the scene's events, collisions) -> LiDAR sweeps
//               -> perception: boxes in the world frame
//                    truth-all      every actor within the sensor's range (the oracle)
//                    truth-visible  the actors some agent's sweep hit (min_points)
//                    blind          nothing: the floor every source is above
//                    none, METHOD/ALIGNER  the cooperative runner on the tick, as codiff run
//                                   fuses it (CooperativeRunner::FuseHeld), placed with the
//                                   ego's true pose (the ego knows where it is; the channel's
//                                   pose noise is on what others send)
//                    METHOD+late/ALIGNER  METHOD's boxes inside the ego's detector grid, late
//                                   fusion's beyond it (fusion.h, WithLateBeyondGrid)
//               -> tracker -> planner on the route ahead -> the ego's speed for the next step
//
// With drive.followers the planner also drives the cars behind the ego, each with its own
// tracker and planner on what the same source gives it as the receiving agent (a method: its own
// run with that agent as the ego). The episode ends at the first collision of any of them, when
// the ego leaves the network (its route done), or after the scenario's frames. Open loop
// (DriveOptions::open_loop), SUMO's driver drives the ego instead of the planner and the source
// only watches: its AP on those frames is the open-loop AP beside the closed-loop one. Only
// perception differs between sources: the tracker, the planner and the scene are the same, and the
// same seed gives the same scene.

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/drive/planner.h"
#include "pipeline/drive/tracker.h"
#include "pipeline/evaluator.h"
#include "sim/scenario.h"

namespace codiff::pipeline {
class LoadedRun;
}

namespace codiff::pipeline::drive {

/// What the planner sees: an oracle, or a method of the registry with an aligner.
struct PerceptionSource {
  enum class Kind { kTruthAll, kTruthVisible, kBlind, kMethod };
  Kind kind = Kind::kTruthAll;
  std::string method;  ///< kMethod: a registry name ("none" is ego-only)
  calib::AlignerKind aligner = calib::AlignerKind::kNone;
  /// METHOD+late: a feature or early method's map ends at the ego's grid (±48 m); beyond it the
  /// source takes late fusion's boxes (the partners' own detections), on the same placement.
  bool late_beyond_grid = false;
  /// "truth-all", "truth-visible", "blind", "none", "late/pcm", "coalign+late/none"
  std::string Name() const;
  /// The registry's methods a cooperative run must hold for it: none for an oracle, METHOD, and
  /// late with late_beyond_grid.
  std::vector<std::string> RunMethods() const;
};

/// "truth-all" | "truth-visible" | "blind" | "none" | "METHOD[+late][/ALIGNER]" (no aligner:
/// none); +late only after a method that fuses points or feature maps.
/// @throws codiff::Error naming `what` for anything else (the method is checked by the run).
PerceptionSource ParseSource(const std::string& text, const std::string& what);

/// Adds what `source` needs of a cooperative run to `methods` and `aligners`, each name once.
void AddRunNeeds(const PerceptionSource& source, std::vector<std::string>* methods,
                 std::vector<calib::AlignerKind>* aligners);

struct DriveOptions {
  PlannerConfig planner;
  TrackerConfig tracker;
  double hard_brake = 4.0;      ///< m/s²: a deceleration beyond it is a hard-braking event
  double sensor_range = 120.0;  ///< m: truth-all's reach around the ego's LiDAR
  int min_points = 1;           ///< truth-visible: points some agent's sweep put on an actor
  std::string video;            ///< a bird's-eye video of the episode to write (video.h), or ""
  /// SUMO's own driver drives the ego (its default, safe speed mode) and the source only
  /// watches: the frames give the method's open-loop AP on the same scene and seed.
  bool open_loop = false;
};

/// One vehicle the planner drove: the ego, or a follower (drive.followers).
struct ControlledOutcome {
  std::string id;               ///< its SUMO id
  int planned_ticks = 0;        ///< ticks its planner commanded its speed
  double travelled = 0;         ///< m
  int hard_brakes = 0;          ///< onsets of decelerations beyond DriveOptions::hard_brake
  double max_deceleration = 0;  ///< m/s², realised
  double final_speed = 0;       ///< m/s at the episode's end
};

struct EpisodeResult {
  std::string source;
  bool open_loop = false;  ///< DriveOptions::open_loop: the ride is SUMO's, only `frames` count
  std::int64_t seed = 0;
  std::vector<std::pair<std::string, double>> drawn;  ///< the scene's speeds and timing
  std::string end;  ///< collision | completed (the scene's goal reached) | time (frames ran out)
  bool collided = false;
  std::string collider;       ///< the controlled vehicle in it: "ego" or "follower_K"
  std::string collided_with;  ///< the other vehicle's SUMO id
  double collision_time = 0;  ///< s since the episode's start
  double min_distance = 0;    ///< m between the ego's box and a conflicting actor's (0: contact)
  double min_ttc = 0;         ///< s: least time to collision with one (closing in the ego's path)
  /// The first tick a confirmed track of the ego's lay on a conflicting actor (its centre within
  /// the actor's footprint grown by kTrackedMargin): s since the start, and the box distance
  /// between the two then. Both infinite when no track ever did: the warning the source gave.
  double first_tracked_time = 0;
  double first_tracked_distance = 0;
  int hard_brakes = 0;          ///< of every controlled vehicle, summed
  double max_deceleration = 0;  ///< m/s², realised (from SUMO's speeds), the most of any
  double route_completion = 0;  ///< of the scene's goal distance (Typology), in [0, 1]
  double travel_time = 0;       ///< s driven
  double score = 0;             ///< DrivingScore
  double wall_seconds = 0;      ///< the episode's own run time (not part of any score)
  /// The source's boxes for the ego against the ground truth of each tick (methods only):
  /// closed-loop AP.
  std::vector<EvalFrame> frames;
  std::vector<ControlledOutcome> controlled;  ///< the ego first
};

/// m: how far outside a conflicting actor's footprint a track's centre may lie and still be on it
/// (EpisodeResult::first_tracked_time): a detection head's cell (0.8 m) plus slack.
inline constexpr double kTrackedMargin = 1.0;

/// 100 × route completion × 0.6 per collision × 0.95 per hard-braking event (CARLA's
/// leaderboard multiplies its route completion by 0.6 for a collision with a vehicle; the
/// hard-braking factor is this testbed's, so that a ride that stops in time by braking hard
/// scores below a smooth one).
double DrivingScore(const EpisodeResult& result);

/// Runs one episode of `scenario` (with drive.typology) for `seed`. `runs`: for a kMethod
/// source, one loaded cooperative run (HoldTicks) per controlled vehicle
/// (sim::ControlledVehicles), each with that vehicle's agent as its ego; empty otherwise.
/// @throws codiff::Error when the scene or the run fails.
EpisodeResult RunEpisode(const sim::Scenario& scenario, std::int64_t seed,
                         const PerceptionSource& source, const std::vector<LoadedRun*>& runs,
                         const DriveOptions& options);

}  // namespace codiff::pipeline::drive
