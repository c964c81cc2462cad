#include "pipeline/drive/planner.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "pipeline/drive/tracker.h"
#include "sim/base/random.h"
#include "tests/error_text.h"

namespace codiff::pipeline::drive {
namespace {

constexpr double kDt = 0.1;
constexpr double kHalfLength = 2.25;  // of the ego and every car here (4.5 m)

// The ego drives the straight path y = 0 in +x; the test integrates its kinematics with the
// planner's commands: the speed command is the next step's speed, the position advances by the
// step's mean speed (exact for constant acceleration).
struct Ego {
  double x = 0.0;
  double v = 14.0;
  void Step(const PlannerCommand& command) {
    x += 0.5 * (v + command.speed) * kDt;
    v = command.speed;
  }
  double front() const { return x + kHalfLength; }
};

Track Car(int id, Eigen::Vector2d position, Eigen::Vector2d velocity = {0.0, 0.0},
          double yaw = 0.0) {
  Track track;
  track.id = id;
  track.position = position;
  track.velocity = velocity;
  track.yaw = yaw;
  track.length = 2.0 * kHalfLength;
  track.width = 1.8;
  track.hits = 10;
  track.confirmed = true;
  return track;
}

PlannerInput Input(const Ego& ego, std::vector<Track> tracks,
                   std::vector<ConflictPoint> conflicts = {}) {
  PlannerInput input;
  input.ego.position = {ego.x, 0.0};
  input.ego.speed = ego.v;
  input.path = {{0.0, 0.0}, {150.0, 0.0}, {300.0, 0.0}};
  input.lane_half_width = 1.6;
  input.tracks = std::move(tracks);
  input.conflicts = std::move(conflicts);
  input.dt = kDt;
  input.desired_speed = 14.0;
  return input;
}

// Every tick of a run towards a stopped car whose rear is at x = 77.75 (its centre 80 m ahead of
// the ego's).
struct StopRun {
  double min_gap = INFINITY;  // m, the stopped car's rear minus the ego's front
  double final_speed = 0.0;
  double hardest_braking = 0.0;      // m/s², over every tick
  double hardest_non_emergency = 0;  // m/s², over ticks not decided by the emergency rule
  double worst_jerk = 0.0;           // m/s³, between ticks neither of which is an emergency
  int emergencies = 0;
  int follows = 0;
};

StopRun RunTowardsStoppedCar(bool perceived) {
  const Track stopped = Car(4, {80.0, 0.0});
  Planner planner;
  Ego ego;
  StopRun run;
  PlannerCommand previous;
  for (int tick = 0; tick < 300; ++tick) {
    const PlannerCommand c =
        planner.Plan(Input(ego, perceived ? std::vector<Track>{stopped} : std::vector<Track>{}));
    const bool emergency = c.reason == PlanReason::kEmergency;
    run.emergencies += emergency;
    run.follows += c.reason == PlanReason::kFollow && c.track_id == 4;
    run.hardest_braking = std::max(run.hardest_braking, -c.acceleration);
    if (!emergency) {
      run.hardest_non_emergency = std::max(run.hardest_non_emergency, -c.acceleration);
    }
    // `previous` starts at 0 m/s², as the planner does: the first tick's change counts too.
    if (!emergency && previous.reason != PlanReason::kEmergency) {
      run.worst_jerk =
          std::max(run.worst_jerk, std::fabs(c.acceleration - previous.acceleration) / kDt);
    }
    previous = c;
    ego.Step(c);
    run.min_gap = std::min(run.min_gap, 80.0 - kHalfLength - ego.front());
  }
  run.final_speed = ego.v;
  return run;
}

// (a) A stopped car 75.5 m ahead of the ego's front at 14 m/s: the kinematic deceleration it
// needs is v² / 2 (gap - s0) = 1.3 m/s², well under b_comfort, so IDM stops the ego at about s0
// (2 m) behind it without the emergency rule; every tick within b_max and the jerk limit.
TEST(Planner, StopsBehindAStoppedCarWithinTheBrakingLimits) {
  const PlannerConfig config;
  const StopRun run = RunTowardsStoppedCar(true);
  EXPECT_LT(run.final_speed, 0.01);
  EXPECT_GE(run.min_gap, 0.5 * config.min_gap);
  EXPECT_LE(run.hardest_braking, config.emergency_decel);
  EXPECT_LE(run.hardest_non_emergency, config.b_max + 1e-12);
  EXPECT_LE(run.worst_jerk, config.jerk_max + 1e-9);
  EXPECT_EQ(run.emergencies, 0);
  EXPECT_EQ(run.follows, 300);
}

// (b) The same road with nothing perceived: the ego cruises into the car's position. This is what
// makes (a) a test: without the track the gap goes negative.
TEST(Planner, WithoutTheTrackTheEgoReachesTheStoppedCar) {
  const StopRun run = RunTowardsStoppedCar(false);
  EXPECT_LT(run.min_gap, 0.0);
  EXPECT_NEAR(run.final_speed, 14.0, 1e-9);
  EXPECT_EQ(run.follows, 0);
}

// A car crossing the ego's path at a junction 40 m ahead (conflict zone: 2.5 m about the point),
// moving +y at 3 m/s from 10.5 m before the point: its centre reaches the point at 3.5 s, 0.8 s
// after the ego at 14 m/s would, and it is in the zone from 1.9 s to 5.1 s. `with_conflict`
// gives the planner the conflict point.
struct CrossingRun {
  double entry_time = INFINITY;   // s: the ego's front reaches the zone
  double track_left = INFINITY;   // s: the car's rear leaves the zone
  double min_speed_before = 1e9;  // m/s, while the ego's front is before the zone
  double hardest_braking = 0.0;   // m/s²
  Ego ego;
  int yields = 0, emergencies = 0;
  PlanReason first_reason = PlanReason::kCruise;
  int first_track = -1;
};

constexpr double kConflictS = 40.0;
constexpr double kZone = 2.5;

Track CrossingCar(double t) { return Car(7, {kConflictS, -10.5 + 3.0 * t}, {0.0, 3.0}, M_PI / 2); }

CrossingRun RunCrossing(bool with_conflict) {
  Planner planner;
  CrossingRun run;
  std::vector<ConflictPoint> conflicts;
  if (with_conflict) conflicts.push_back({kConflictS, {kConflictS, 0.0}});
  for (int tick = 0; tick < 150; ++tick) {
    const double t = tick * kDt;
    const Track car = CrossingCar(t);
    const PlannerCommand c = planner.Plan(Input(run.ego, {car}, conflicts));
    if (tick == 0) {
      run.first_reason = c.reason;
      run.first_track = c.track_id;
    }
    run.yields += c.reason == PlanReason::kYield;
    run.emergencies += c.reason == PlanReason::kEmergency;
    run.hardest_braking = std::max(run.hardest_braking, -c.acceleration);
    if (run.ego.front() < kConflictS - kZone) {
      run.min_speed_before = std::min(run.min_speed_before, run.ego.v);
    } else {
      run.entry_time = std::min(run.entry_time, t);
    }
    if (car.position.y() - kHalfLength > kZone) run.track_left = std::min(run.track_left, t);
    run.ego.Step(c);
  }
  return run;
}

// (c) The ego yields from the first tick and stops at the stop line: the car holds the zone
// until 5.1 s (6.1 s with the margin), longer than the ego takes to brake to a stop there from
// 14 m/s. It enters only after the car has left, at least yield_margin later, since it went when
// even its earliest arrival (full acceleration) was that late. Then it drives on.
TEST(Planner, YieldsToACrossingCarAtAConflictPointAndProceedsAfterIt) {
  const PlannerConfig config;
  const CrossingRun run = RunCrossing(true);
  EXPECT_EQ(run.first_reason, PlanReason::kYield);
  EXPECT_EQ(run.first_track, 7);
  EXPECT_LT(run.min_speed_before, 0.05);
  ASSERT_LT(run.entry_time, INFINITY) << "the ego never proceeded";
  EXPECT_GE(run.entry_time - run.track_left, config.yield_margin - 1e-9);
  EXPECT_GT(run.ego.front(), kConflictS + 20.0);
  EXPECT_GT(run.ego.v, 10.0);
  EXPECT_EQ(run.emergencies, 0);
  EXPECT_LE(run.hardest_braking, config.b_max + 1e-12);
}

// Without the conflict point the planner sees the car only once it is in the path, 1 s or less
// ahead: the emergency rule fires, too late to keep the ego out of the zone while the car is in
// it. The yield rule is what makes (c) safe.
TEST(Planner, WithoutTheConflictPointTheCrossingCarIsAnEmergency) {
  const CrossingRun run = RunCrossing(false);
  EXPECT_EQ(run.yields, 0);
  EXPECT_GT(run.emergencies, 0);
  EXPECT_LT(run.entry_time, run.track_left);  // and too late: it enters the zone with the car
}

// Speeds of a 10 s run behind a car at 5 m/s starting 30 m ahead at lateral offset `lateral`, and
// whether any tick was decided by something other than cruising.
struct SideRun {
  double min_speed = INFINITY;
  bool all_cruise = true;
};

SideRun RunBesideCarAt(double lateral) {
  Planner planner;
  Ego ego;
  SideRun run;
  for (int tick = 0; tick < 100; ++tick) {
    const Track car = Car(3, {30.0 + 5.0 * tick * kDt, lateral}, {5.0, 0.0});
    const PlannerCommand c = planner.Plan(Input(ego, {car}));
    run.all_cruise = run.all_cruise && c.reason == PlanReason::kCruise && c.track_id == -1;
    ego.Step(c);
    run.min_speed = std::min(run.min_speed, ego.v);
  }
  return run;
}

// (d) A slower car in the adjacent lane (3.2 m over: its near side 2.3 m from the centre line,
// beyond the 1.6 m half-width) never slows the ego, which passes it at 14 m/s. The same car 2 m
// over overlaps the lane by 0.5 m, and in the lane's centre it is a leader: both slow the ego.
TEST(Planner, ACarInTheAdjacentLaneDoesNotSlowTheEgo) {
  const SideRun adjacent = RunBesideCarAt(3.2);
  EXPECT_TRUE(adjacent.all_cruise);
  EXPECT_DOUBLE_EQ(adjacent.min_speed, 14.0);
  for (const double lateral : {2.0, 0.0}) {
    const SideRun in_lane = RunBesideCarAt(lateral);
    EXPECT_FALSE(in_lane.all_cruise) << lateral;
    EXPECT_LT(in_lane.min_speed, 6.0) << lateral;
  }
}

// A car 20 m ahead in the adjacent lane, headed the ego's way (its near side 2.3 m from the
// centre line, 0.7 m beyond the half-width), moving across at 1.6 m/s, SUMO's 2 s lane change:
// in cut_in_horizon (1 s) it would be 0.9 m into the lane, so it is a leader already. Moving
// across below cut_in_speed, away, only along, or headed across the path, it is not.
TEST(Planner, ACarCuttingInIsALeaderBeforeItIsInTheLane) {
  const auto reason = [](Eigen::Vector2d velocity, double yaw = 0.0, double lateral = 3.2) {
    return Planner().Plan(Input(Ego{}, {Car(5, {20.0 + 4.5, lateral}, velocity, yaw)})).reason;
  };
  EXPECT_EQ(reason({4.0, -1.6}), PlanReason::kFollow);
  EXPECT_EQ(reason({0.0, -1.6}), PlanReason::kFollow);  // setting off: across before along
  EXPECT_EQ(reason({4.0, -0.7}), PlanReason::kCruise);  // below cut_in_speed
  EXPECT_EQ(reason({4.0, 1.6}), PlanReason::kCruise);   // leaving
  EXPECT_EQ(reason({4.0, 0.0}), PlanReason::kCruise);
  // Crossing, its near side 2.75 m off: yield's case, however fast it comes.
  EXPECT_EQ(reason({0.0, -5.0}, -M_PI / 2, 5.0), PlanReason::kCruise);
  PlannerConfig no_foresight;
  no_foresight.cut_in_horizon = 0.0;
  EXPECT_EQ(Planner(no_foresight).Plan(Input(Ego{}, {Car(5, {24.5, 3.2}, {4.0, -1.6})})).reason,
            PlanReason::kCruise);
}

// The planned stretch of a path (the video's plan): its ends interpolated on their segments,
// the corners between kept, clamped to the path.
TEST(Path, BetweenCutsThePolylineAtItsArcLengths) {
  const Path path({{0.0, 0.0}, {10.0, 0.0}, {10.0, 10.0}}, "test");
  const std::vector<Eigen::Vector2d> cut = path.Between(4.0, 15.0);
  ASSERT_EQ(cut.size(), 3u);
  EXPECT_TRUE(cut[0].isApprox(Eigen::Vector2d(4.0, 0.0)));
  EXPECT_TRUE(cut[1].isApprox(Eigen::Vector2d(10.0, 0.0)));
  EXPECT_TRUE(cut[2].isApprox(Eigen::Vector2d(10.0, 5.0)));
  const std::vector<Eigen::Vector2d> past = path.Between(18.0, 40.0);
  ASSERT_EQ(past.size(), 2u);
  EXPECT_TRUE(past[1].isApprox(Eigen::Vector2d(10.0, 10.0)));  // the end, not beyond
}

// A lane narrower than the ego (half-width 0.5 m, the ego's 0.9 m): a car whose near side is
// 0.6 m from the centre line is still in the ego's way.
TEST(Planner, ANarrowLaneStillCountsTheEgosOwnWidth) {
  Planner planner;
  PlannerInput input = Input(Ego{}, {Car(2, {30.0, 1.5})});
  input.lane_half_width = 0.5;
  EXPECT_EQ(planner.Plan(input).reason, PlanReason::kFollow);
  input.lane_half_width = 1.6;
  input.tracks = {Car(2, {30.0, 2.6})};  // near side 1.7 m: off the 1.6 m half-width
  EXPECT_EQ(Planner().Plan(input).reason, PlanReason::kCruise);
}

// (e) Cruising at 14 m/s, a stopped car appears with its rear 8 m ahead: time to collision
// 8 / 14 = 0.57 s < ttc_emergency (1 s), so the ego brakes at the emergency deceleration at once,
// not ramped by the jerk limit. At 16 m ahead (1.14 s) it is a leader and the braking ramps in
// at jerk_max.
TEST(Planner, ATrackSuddenlyCloseAheadIsAnEmergency) {
  const PlannerConfig config;
  for (const double gap : {8.0, 16.0}) {
    Planner planner;
    Ego ego;
    for (int tick = 0; tick < 10; ++tick) {
      const PlannerCommand c = planner.Plan(Input(ego, {}));
      ASSERT_EQ(c.reason, PlanReason::kCruise);
      ASSERT_EQ(c.acceleration, 0.0);
      ego.Step(c);
    }
    const Track ahead = Car(5, {ego.front() + gap + kHalfLength, 0.0});
    const PlannerCommand c = planner.Plan(Input(ego, {ahead}));
    EXPECT_EQ(c.track_id, 5) << gap;
    if (gap == 8.0) {
      EXPECT_EQ(c.reason, PlanReason::kEmergency);
      EXPECT_EQ(c.acceleration, -config.emergency_decel);
      EXPECT_DOUBLE_EQ(c.speed, 14.0 - config.emergency_decel * kDt);
    } else {
      EXPECT_EQ(c.reason, PlanReason::kFollow);
      EXPECT_DOUBLE_EQ(c.acceleration, -config.jerk_max * kDt);
    }
  }
}

// The ego's path from perception to command: noisy detections (0.3 m) of the stopped car of (a)
// through the tracker, its confirmed tracks to the planner. Returns every command.
std::vector<PlannerCommand> RunThroughTheTracker(std::uint64_t seed, double* min_gap) {
  Tracker tracker;
  Planner planner;
  Rng rng(seed);
  Ego ego;
  std::vector<PlannerCommand> commands;
  *min_gap = INFINITY;
  for (int tick = 0; tick < 300; ++tick) {
    Observation car;
    car.center = Eigen::Vector2d(80.0, 0.0) + 0.3 * Eigen::Vector2d(rng.Gaussian(), rng.Gaussian());
    car.yaw = 0.05 * rng.Gaussian();
    tracker.Update(tick * kDt, {car});
    commands.push_back(planner.Plan(Input(ego, tracker.Confirmed(), {})));
    ego.Step(commands.back());
    *min_gap = std::min(*min_gap, 80.0 - kHalfLength - ego.front());
  }
  return commands;
}

// (a) again with perception in the loop: the ego still stops short of the car by at least s0/2
// (the gap's noise is the tracker's 0.2 m position σ).
TEST(Planner, StopsBehindAStoppedCarSeenThroughTheTracker) {
  double min_gap = 0.0;
  const std::vector<PlannerCommand> commands = RunThroughTheTracker(31, &min_gap);
  EXPECT_GE(min_gap, 0.5 * PlannerConfig{}.min_gap);
  EXPECT_LT(min_gap, 3.0 * PlannerConfig{}.min_gap);  // it did drive up to the car
  for (const PlannerCommand& c : commands) EXPECT_NE(c.reason, PlanReason::kEmergency);
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// (f) The same inputs give the same commands bit for bit: the tracker and the planner twice over
// the same seeded detections, and the crossing of (c) twice.
TEST(Planner, IsDeterministic) {
  double gap_a = 0.0, gap_b = 0.0;
  const std::vector<PlannerCommand> a = RunThroughTheTracker(99, &gap_a);
  const std::vector<PlannerCommand> b = RunThroughTheTracker(99, &gap_b);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_TRUE(SameBits(a[i].acceleration, b[i].acceleration)) << i;
    EXPECT_TRUE(SameBits(a[i].speed, b[i].speed)) << i;
    EXPECT_EQ(a[i].reason, b[i].reason) << i;
    EXPECT_EQ(a[i].track_id, b[i].track_id) << i;
  }
  EXPECT_TRUE(SameBits(gap_a, gap_b));
  const CrossingRun first = RunCrossing(true), second = RunCrossing(true);
  EXPECT_TRUE(SameBits(first.ego.x, second.ego.x));
  EXPECT_TRUE(SameBits(first.ego.v, second.ego.v));
  EXPECT_TRUE(SameBits(first.entry_time, second.entry_time));
}

TEST(Planner, ReasonsHaveNames) {
  EXPECT_STREQ(config::NameOf(PlanReason::kCruise), "cruise");
  EXPECT_STREQ(config::NameOf(PlanReason::kFollow), "follow");
  EXPECT_STREQ(config::NameOf(PlanReason::kYield), "yield");
  EXPECT_STREQ(config::NameOf(PlanReason::kEmergency), "emergency");
}

std::string ConfigError(void (*change)(PlannerConfig*)) {
  PlannerConfig config;
  change(&config);
  return ErrorText([&] { config.Validate("drive.yaml"); }, "");
}

// (g)
TEST(Planner, ConfigErrorsNameTheField) {
  EXPECT_EQ(ConfigError([](PlannerConfig*) {}), "");
  EXPECT_EQ(ConfigError([](PlannerConfig* c) { c->a_max = 0.0; }),
            "drive.yaml: planner field 'a_max' must be positive and finite, got 0");
  EXPECT_EQ(ConfigError([](PlannerConfig* c) { c->time_headway = -1.0; }),
            "drive.yaml: planner field 'time_headway' must be positive and finite, got -1");
  EXPECT_EQ(ConfigError([](PlannerConfig* c) { c->stop_margin = -0.5; }),
            "drive.yaml: planner field 'stop_margin' must be finite and >= 0, got -0.5");
  EXPECT_EQ(ConfigError([](PlannerConfig* c) { c->b_max = 4.0; }),
            "drive.yaml: planner field 'b_max' must be finite and >= b_comfort (4.5), got 4");
  EXPECT_EQ(ConfigError([](PlannerConfig* c) { c->emergency_decel = 5.0; }),
            "drive.yaml: planner field 'emergency_decel' must be finite and >= b_max (6), got 5");
  PlannerConfig bad;
  bad.jerk_max = INFINITY;
  EXPECT_EQ(ErrorText([&] { Planner planner(bad); }),
            "planner config: planner field 'jerk_max' must be positive and finite, got inf");
}

TEST(Planner, InputErrors) {
  Planner planner;
  const PlannerInput good = Input(Ego{}, {});
  PlannerInput input = good;
  input.dt = 0.0;
  EXPECT_EQ(ErrorText([&] { planner.Plan(input); }),
            "planner input: 'dt' must be positive and finite, got 0");
  input = good;
  input.ego.speed = -1.0;
  EXPECT_EQ(ErrorText([&] { planner.Plan(input); }),
            "planner input: the ego's position, yaw and speed must be finite, speed >= 0");
  input = good;
  input.path = {{0.0, 0.0}, {0.0, 0.0}};
  EXPECT_EQ(ErrorText([&] { planner.Plan(input); }),
            "planner input: the path needs at least two distinct points, got 1");
  input = good;
  input.tracks = {Car(9, {NAN, 0.0})};
  EXPECT_EQ(ErrorText([&] { planner.Plan(input); }),
            "planner input: track 9 must be finite with a positive size");
}

}  // namespace
}  // namespace codiff::pipeline::drive
