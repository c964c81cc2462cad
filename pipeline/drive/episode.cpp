#include "pipeline/drive/episode.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>

#include "pipeline/bev_box.h"
#include "pipeline/calib/se2.h"
#include "pipeline/cooperative/fusion.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/cooperative/runner.h"
#include "pipeline/drive/path.h"
#include "pipeline/drive/video.h"
#include "pipeline/frame_source.h"
#include "pipeline/ground_truth.h"
#include "pipeline/run/run_episodes.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/stopwatch.h"
#include "sim/traffic.h"
#include "sim/typology.h"

namespace codiff::pipeline::drive {

namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

Box3d BoxOf(const sim::Actor& a) { return {a.center, a.size, a.yaw}; }

double PointSegment(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / std::max(ab.squaredNorm(), 1e-12), 0.0, 1.0);
  return (a + t * ab - p).norm();
}

// The least distance between two boxes on the ground, 0 when they overlap.
double BoxDistance(const Box3d& a, const Box3d& b) {
  if (BevIntersectionArea(a, b) > 0) return 0.0;
  const auto ca = BevCorners(a), cb = BevCorners(b);
  double best = kInfinity;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      best = std::min({best, PointSegment(ca[i], cb[j], cb[(j + 1) % 4]),
                       PointSegment(cb[i], ca[j], ca[(j + 1) % 4])});
    }
  }
  return best;
}

// A box of the ego's LiDAR frame E in the world, by X_W_E.
Observation ToWorld(const Detection& d, const sim::PlanarPose& X_W_E, int source_id) {
  const double c = std::cos(X_W_E.yaw), s = std::sin(X_W_E.yaw);
  Observation o;
  const Eigen::Vector2d p = d.box.center.head<2>();
  o.center =
      X_W_E.position.head<2>() + Eigen::Vector2d(c * p.x() - s * p.y(), s * p.x() + c * p.y());
  o.yaw = calib::WrapAngle(d.box.yaw + X_W_E.yaw);
  o.length = d.box.size.x();
  o.width = d.box.size.y();
  o.score = std::clamp(d.score, 0.0, 1.0);
  o.source_id = source_id;
  return o;
}

// The oracles: every actor but the ego within reach, or those some agent's sweep hit.
std::vector<Observation> TruthObservations(const PerceptionSource& source,
                                           const CooperativeFrame& frame, std::size_t ego,
                                           const DriveOptions& options) {
  sim::EvaluationConfig eval;
  const double r = options.sensor_range;
  eval.range = {-r, -r, -10.0, r, r, 10.0};
  eval.min_points = options.min_points;
  std::vector<Observation> out;
  const AgentFrame& e = frame.agents[ego];
  for (const GroundTruthBox& b : GroundTruth(frame, ego, eval)) {
    if (b.uid == e.actor_uid || b.distance > r) continue;
    if (source.kind == PerceptionSource::Kind::kTruthVisible && !b.visible) continue;
    Detection d;
    d.box = {b.center, b.size, b.yaw};
    d.score = 1.0;
    out.push_back(ToWorld(d, e.lidar, b.uid));
  }
  return out;
}

// What `source` sees of the tick as agent `ego_index` of the frame receives it, in the world
// frame; a method's boxes are also kept, with the tick's ground truth, in `scored` (closed-loop
// AP) unless it is null.
std::vector<Observation> Perceive(const PerceptionSource& source, const CooperativeFrame& frame,
                                  std::size_t ego_index, CooperativeRunner* runner,
                                  const DriveOptions& options, std::vector<EvalFrame>* scored) {
  if (source.kind == PerceptionSource::Kind::kBlind) return {};
  if (source.kind != PerceptionSource::Kind::kMethod) {
    return TruthObservations(source, frame, ego_index, options);
  }
  runner->Process(frame);
  std::vector<int> senders;
  const CooperativeRunner::HeldReception held = runner->Held(0);
  for (const auto& m : held.messages) senders.push_back(m.sender);
  std::vector<Detection> boxes = runner->FuseHeld(source.method, source.aligner, 0, senders);
  if (source.late_beyond_grid) {
    const DetectorConfig& detector = runner->DetectorSettings();
    boxes =
        WithLateBeyondGrid(std::move(boxes), runner->FuseHeld("late", source.aligner, 0, senders),
                           GridEvalRange(detector.grid), detector.postprocess.nms_iou);
  }
  std::vector<Observation> seen;
  EvalFrame eval{held.frame, {}, held.truth};
  for (const Detection& d : boxes) {
    seen.push_back(ToWorld(d, frame.agents[ego_index].lidar, -1));
    eval.detections.push_back({d.box, d.score});
  }
  if (scored != nullptr) scored->push_back(std::move(eval));
  return seen;
}

// A vehicle the planner drives: its own tracker and planner, and for a method source the run
// that receives the messages as it does.
struct Driven {
  Driven(std::string id, int slot, const DriveOptions& options, CooperativeRunner* receiver)
      : agent(slot), tracker(options.tracker), planner(options.planner), runner(receiver) {
    outcome.id = std::move(id);
  }
  int agent;  ///< its agent id (its slot in agents.ids)
  Tracker tracker;
  Planner planner;
  CooperativeRunner* runner;
  std::vector<Track> tracks;  ///< the confirmed ones its planner drives on
  ControlledOutcome outcome;
  double last_speed = -1;
  bool braking = false;
};

// Its speeds: hard-braking onsets, the hardest deceleration, the distance.
void MeasureDriven(const sim::Actor& actor, double dt, const DriveOptions& options, Driven* v) {
  ControlledOutcome& o = v->outcome;
  if (v->last_speed >= 0) {
    const double deceleration = (v->last_speed - actor.speed) / dt;
    o.max_deceleration = std::max(o.max_deceleration, deceleration);
    const bool hard = deceleration > options.hard_brake;
    if (hard && !v->braking) ++o.hard_brakes;
    v->braking = hard;
  }
  v->last_speed = o.final_speed = actor.speed;
  o.travelled += actor.speed * dt;
}

// The frame's actor with SUMO id `id`, or null.
const sim::Actor* FindActor(const CooperativeFrame& frame, const std::string& id) {
  const auto a = std::find_if(frame.actors.begin(), frame.actors.end(),
                              [&id](const sim::Actor& actor) { return actor.id == id; });
  return a == frame.actors.end() ? nullptr : &*a;
}

// What the episode accumulates tick by tick.
struct Ride {
  EpisodeResult result;
  std::vector<Driven> driven;  ///< the ego first
};

// The ego's distances and times to the conflicting actors, and its time on the road.
void Measure(const CooperativeFrame& frame, const sim::Actor& ego,
             const std::vector<std::string>& conflicting, double dt, Ride* ride) {
  EpisodeResult& r = ride->result;
  for (const std::string& id : conflicting) {
    const sim::Actor* other = FindActor(frame, id);
    if (other == nullptr) continue;
    const double distance = BoxDistance(BoxOf(ego), BoxOf(*other));
    r.min_distance = std::min(r.min_distance, distance);
    const Eigen::Vector2d d = (other->center - ego.center).head<2>();
    const Eigen::Vector2d closing_velocity = (ego.velocity - other->velocity).head<2>();
    const double closing = d.norm() > 1e-6 ? closing_velocity.dot(d) / d.norm() : 0.0;
    if (closing > 0.1) r.min_ttc = std::min(r.min_ttc, distance / closing);
  }
  r.travel_time += dt;
}

// The first tick the ego's confirmed tracks hold a conflicting actor: when, and how far away.
void NoticeConflicts(const CooperativeFrame& frame, const sim::Actor& ego,
                     const std::vector<std::string>& conflicting, const std::vector<Track>& tracks,
                     Ride* ride) {
  EpisodeResult& r = ride->result;
  if (std::isfinite(r.first_tracked_time)) return;
  for (const std::string& id : conflicting) {
    const sim::Actor* other = FindActor(frame, id);
    if (other == nullptr) continue;
    const bool tracked = std::any_of(tracks.begin(), tracks.end(), [other](const Track& t) {
      return BevContains(BoxOf(*other), t.position, kTrackedMargin);
    });
    if (!tracked) continue;
    r.first_tracked_time = r.travel_time;
    r.first_tracked_distance = BoxDistance(BoxOf(ego), BoxOf(*other));
    return;
  }
}

// What the episode reads of its scene. The traffic (and its scene) close with the run's last
// frame, so the loop and the end read this copy.
struct SceneFacts {
  double goal = 0;
  bool ends_at_goal = false;
  std::vector<std::string> conflicting;
  double ego_speed = 0;  ///< the drawn one, the planner's desired speed
};

// The result before the first tick (what is drawn, the bounds minima start from), and the facts.
SceneFacts Begin(const PerceptionSource& source, std::int64_t seed, const sim::Typology& scene,
                 EpisodeResult* r) {
  r->source = source.Name();
  r->seed = seed;
  r->drawn = scene.drawn();
  r->end = "time";
  r->min_distance = r->min_ttc = kInfinity;
  r->first_tracked_time = r->first_tracked_distance = kInfinity;
  return {scene.GoalDistance(), scene.EndsAtGoal(), scene.Conflicting(),
          sim::InitialEgoSpeed(scene)};
}

std::vector<Track> Confirmed(const std::vector<Track>& tracks) {
  std::vector<Track> out;
  for (const Track& t : tracks) {
    if (t.confirmed) out.push_back(t);
  }
  return out;
}

// The first of the step's collisions a controlled vehicle is in, if any: the episode ends with
// it.
void RecordCollision(const std::vector<sim::SumoCollision>& collisions,
                     const std::vector<Driven>& driven, EpisodeResult* r) {
  const auto controlled = [&driven](const std::string& id) {
    return std::any_of(driven.begin(), driven.end(),
                       [&id](const Driven& v) { return v.outcome.id == id; });
  };
  for (const sim::SumoCollision& c : collisions) {
    const bool by_collider = controlled(c.collider);
    if (!by_collider && !controlled(c.victim)) continue;
    r->collided = true;
    r->collider = by_collider ? c.collider : c.victim;
    r->collided_with = by_collider ? c.victim : c.collider;
    r->collision_time = r->travel_time;
    r->end = "collision";
    return;
  }
}

// A tick's steering: the planner's command and, for the video, where it takes the ego in the
// next kPlanSeconds at that acceleration (along the route, up to a stop) and the conflicts.
struct Steering {
  PlannerCommand command;
  std::vector<Eigen::Vector2d> plan, conflicts;  ///< world frame
};
constexpr double kPlanSeconds = 3.0;

// The route ahead the command covers in kPlanSeconds, from the ego's front.
std::vector<Eigen::Vector2d> PlannedPath(const Path& path, const PlannerInput& in,
                                         const PlannerCommand& command) {
  const double v = in.ego.speed, a = command.acceleration, t = kPlanSeconds;
  double distance = v * t + 0.5 * a * t * t;
  if (a < 0 && v + a * t < 0) distance = v * v / (-2.0 * a);  // it stops first
  const Eigen::Vector2d forward(std::cos(in.ego.yaw), std::sin(in.ego.yaw));
  const double front = path.Project(in.ego.position + 0.5 * in.ego.length * forward).s;
  return path.Between(front, front + std::max(distance, 0.5));
}

// The planner on the route ahead and the tracks; its speed is what SUMO drives the vehicle
// `ego` at next. None while it is between lanes for a step (no route ahead to plan on).
std::optional<Steering> Steer(const sim::Actor& ego, const std::vector<Track>& tracks, double dt,
                              double v0, sim::Traffic* traffic, Planner* planner) {
  const std::vector<Eigen::Vector2d> ahead = traffic->session().RouteAhead(ego.id);
  if (ahead.size() < 2) return std::nullopt;
  const Path path(ahead, "the ego's route ahead");
  PlannerInput in;
  in.ego = {ego.center.head<2>(), ego.yaw, ego.speed, ego.size.x(), ego.size.y()};
  in.path = ahead;
  in.conflicts = JunctionConflicts(path, traffic->roads());
  in.tracks = tracks;
  in.dt = dt;
  in.desired_speed = v0;
  Steering steering;
  steering.command = planner->Plan(in);
  traffic->session().SetSpeed(ego.id, steering.command.speed);
  steering.plan = PlannedPath(path, in, steering.command);
  for (const ConflictPoint& c : in.conflicts) steering.conflicts.push_back(c.point);
  return steering;
}

// The vehicles the planner drives, each with its run's runner begun on this episode for a
// method source (null for the others).
std::vector<Driven> DrivenVehicles(const sim::Scenario& scenario, const PerceptionSource& source,
                                   std::int64_t seed, const std::vector<LoadedRun*>& runs,
                                   const DriveOptions& options) {
  const std::vector<std::string> ids = sim::ControlledVehicles(scenario.drive);
  const bool method = source.kind == PerceptionSource::Kind::kMethod;
  if (method && runs.size() != ids.size()) {
    throw MakeError("drive: source ", source.Name(), " needs a loaded run per controlled vehicle (",
                    ids.size(), "), got ", runs.size());
  }
  std::vector<Driven> driven;
  for (std::size_t k = 0; k < ids.size(); ++k) {
    const auto slot = std::find(scenario.agents.ids.begin(), scenario.agents.ids.end(), ids[k]);
    CooperativeRunner* runner = method ? &runs[k]->runner() : nullptr;
    if (runner != nullptr) {
      runner->BeginEpisode(source.Name() + ":" + std::to_string(seed) +
                           (options.open_loop ? ":open-loop" : ""));
    }
    driven.emplace_back(ids[k], static_cast<int>(slot - scenario.agents.ids.begin()), options,
                        runner);
  }
  return driven;
}

// One tick of the video: the ego's sweep, the tracks and its plan in its frame.
void Film(const CooperativeFrame& frame, std::size_t ego_index, const std::vector<Track>& tracks,
          const Steering& steering, const std::string& caption, EpisodeVideo* video) {
  const AgentFrame& e = frame.agents[ego_index];
  video->Add(e.cloud, e.lidar, frame.actors, tracks, steering.plan, steering.conflicts, caption);
}

std::string Caption(const EpisodeResult& r, std::int64_t tick, const sim::Actor& ego,
                    const std::string& what) {
  char text[160];
  std::snprintf(text, sizeof(text), "%s seed %lld  tick %lld  %.1f m/s  %s", r.source.c_str(),
                static_cast<long long>(r.seed), static_cast<long long>(tick), ego.speed,
                what.c_str());
  return text;
}

// Whether the episode ends at this tick: at a collision (filmed, and held in the video), or at
// the scene's goal when reaching it ends the scene.
bool EndsHere(const CooperativeFrame& frame, std::size_t ego_index, const sim::Actor& ego,
              const std::vector<Track>& tracks, const SceneFacts& facts, Ride* ride,
              EpisodeVideo* video) {
  EpisodeResult& r = ride->result;
  if (r.collided) {
    if (video != nullptr) {
      Film(frame, ego_index, tracks, {}, Caption(r, frame.tick, ego, ""), video);
      video->Collision(Caption(r, frame.tick, ego, "COLLISION with " + r.collided_with));
    }
    return true;
  }
  if (!facts.ends_at_goal || ride->driven.front().outcome.travelled < facts.goal) return false;
  r.end = "completed";
  return true;
}

// Open loop: SUMO's own driver takes the controlled vehicles back, with its safe gap and right
// of way.
void HandToSumo(const std::vector<Driven>& driven, sim::Traffic* traffic) {
  for (const Driven& v : driven) {
    traffic->session().SetSpeedMode(v.outcome.id, sim::SpeedMode::kDefault);
    traffic->session().SetSpeed(v.outcome.id, -1.0);
  }
}

// Each controlled vehicle still on the road perceives the tick and, in closed loop, its planner
// sets its speed for the next step; the ego's boxes are scored, and its steering filmed.
void Drive(const CooperativeFrame& frame, const PerceptionSource& source, double v0, double dt,
           const DriveOptions& options, sim::Traffic* traffic, Ride* ride, EpisodeVideo* video) {
  for (Driven& v : ride->driven) {
    const sim::Actor* actor = FindActor(frame, v.outcome.id);
    if (actor == nullptr) continue;  // a follower done with its route
    const bool ego = &v == &ride->driven.front();
    const std::size_t index = frame.IndexOfAgent(v.agent, "drive " + v.outcome.id);
    const std::vector<Observation> seen =
        Perceive(source, frame, index, v.runner, options, ego ? &ride->result.frames : nullptr);
    v.tracks = Confirmed(v.tracker.Update(frame.time, seen));
    if (options.open_loop) continue;
    const std::optional<Steering> steering = Steer(*actor, v.tracks, dt, v0, traffic, &v.planner);
    if (!steering) continue;  // between lanes for a step: keep the last command
    ++v.outcome.planned_ticks;
    if (ego && video != nullptr) {
      Film(frame, index, v.tracks, *steering,
           Caption(ride->result, frame.tick, *actor, config::NameOf(steering->command.reason)),
           video);
    }
  }
}

// The episode's totals from its vehicles' outcomes.
void Finish(const SceneFacts& facts, EpisodeResult* r, const std::vector<Driven>& driven) {
  for (const Driven& v : driven) {
    r->controlled.push_back(v.outcome);
    r->hard_brakes += v.outcome.hard_brakes;
    r->max_deceleration = std::max(r->max_deceleration, v.outcome.max_deceleration);
  }
  r->route_completion = std::min(1.0, driven.front().outcome.travelled / facts.goal);
  r->score = DrivingScore(*r);
}

}  // namespace

std::string PerceptionSource::Name() const {
  switch (kind) {
    case Kind::kTruthAll:
      return "truth-all";
    case Kind::kTruthVisible:
      return "truth-visible";
    case Kind::kBlind:
      return "blind";
    case Kind::kMethod:
      break;
  }
  const std::string name = late_beyond_grid ? method + "+late" : method;
  return name == "none" ? name : name + "/" + config::NameOf(aligner);
}

std::vector<std::string> PerceptionSource::RunMethods() const {
  if (kind != Kind::kMethod) return {};
  if (late_beyond_grid) return {method, "late"};
  return {method};
}

void AddRunNeeds(const PerceptionSource& source, std::vector<std::string>* methods,
                 std::vector<calib::AlignerKind>* aligners) {
  if (source.kind != PerceptionSource::Kind::kMethod) return;
  for (const std::string& m : source.RunMethods()) {
    if (std::find(methods->begin(), methods->end(), m) == methods->end()) methods->push_back(m);
  }
  if (std::find(aligners->begin(), aligners->end(), source.aligner) == aligners->end()) {
    aligners->push_back(source.aligner);
  }
}

PerceptionSource ParseSource(const std::string& text, const std::string& what) {
  PerceptionSource s;
  if (text == "truth-all") return s;
  s.kind = PerceptionSource::Kind::kTruthVisible;
  if (text == "truth-visible") return s;
  s.kind = PerceptionSource::Kind::kBlind;
  if (text == "blind") return s;
  s.kind = PerceptionSource::Kind::kMethod;
  const std::size_t slash = text.find('/');
  s.method = text.substr(0, slash);
  const std::string beyond = "+late";
  if (s.method.size() > beyond.size() &&
      s.method.compare(s.method.size() - beyond.size(), beyond.size(), beyond) == 0) {
    s.method.resize(s.method.size() - beyond.size());
    s.late_beyond_grid = true;
  }
  if (s.method.empty()) {
    throw MakeError(what, ": '", text,
                    "': expected truth-all | truth-visible | blind | none | "
                    "METHOD[+late]/ALIGNER");
  }
  const MethodInfo* info = FindCooperativeMethod(s.method);
  if (info == nullptr) {
    throw MakeError(what, ": '", text, "': no method '", s.method,
                    "' (expected truth-all | "
                    "truth-visible | blind | METHOD[+late][/ALIGNER], METHOD one of ",
                    CooperativeMethodNames(), ")");
  }
  if (s.late_beyond_grid && info->message != MessageKind::kFeatures &&
      info->message != MessageKind::kPoints) {
    throw MakeError(what, ": '", text,
                    "': +late adds late fusion's boxes beyond the grid of a "
                    "method that fuses feature maps or points; '",
                    s.method, "' fuses neither");
  }
  if (slash != std::string::npos) {
    s.aligner = config::ParseEnum<calib::AlignerKind>(text.substr(slash + 1),
                                                      what + " '" + text + "': aligner");
  }
  return s;
}

double DrivingScore(const EpisodeResult& r) {
  return 100.0 * r.route_completion * (r.collided ? 0.6 : 1.0) * std::pow(0.95, r.hard_brakes);
}

EpisodeResult RunEpisode(const sim::Scenario& scenario, std::int64_t seed,
                         const PerceptionSource& source, const std::vector<LoadedRun*>& runs,
                         const DriveOptions& options) {
  if (!scenario.drive.enabled()) {
    throw MakeError(scenario.source_file,
                    ": 'drive.typology': not set (codiff drive needs a "
                    "closed-loop scene)");
  }
  const Stopwatch watch;
  SimulatedFrames frames(scenario, seed);
  sim::Traffic* traffic = frames.traffic();
  Ride ride;
  EpisodeResult& r = ride.result;
  const SceneFacts facts = Begin(source, seed, *traffic->typology(), &r);
  const double dt = scenario.sumo.step;
  ride.driven = DrivenVehicles(scenario, source, seed, runs, options);
  r.open_loop = options.open_loop;
  if (options.open_loop) HandToSumo(ride.driven, traffic);
  std::unique_ptr<EpisodeVideo> video;
  if (!options.video.empty()) video = std::make_unique<EpisodeVideo>(options.video);
  while (std::optional<CooperativeFrame> frame = frames.Next()) {
    RecordCollision(traffic->collisions(), ride.driven, &r);
    const sim::Actor* ego = FindActor(*frame, "ego");
    if (ego == nullptr) {  // it left the network: past any goal
      r.end = "completed";
      Driven& e = ride.driven.front();
      e.outcome.travelled = std::max(e.outcome.travelled, facts.goal);
      break;
    }
    Measure(*frame, *ego, facts.conflicting, dt, &ride);
    for (Driven& v : ride.driven) {
      if (const sim::Actor* actor = FindActor(*frame, v.outcome.id)) {
        MeasureDriven(*actor, dt, options, &v);
      }
    }
    const std::size_t ego_index = frame->IndexOfAgent(0, "drive ego");
    if (EndsHere(*frame, ego_index, *ego, ride.driven.front().tracks, facts, &ride, video.get())) {
      break;
    }
    Drive(*frame, source, facts.ego_speed, dt, options, traffic, &ride, video.get());
    NoticeConflicts(*frame, *ego, facts.conflicting, ride.driven.front().tracks, &ride);
  }
  Finish(facts, &r, ride.driven);
  r.wall_seconds = watch.Milliseconds() / 1000.0;
  return r;
}

}  // namespace codiff::pipeline::drive
