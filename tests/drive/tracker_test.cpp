#include "pipeline/drive/tracker.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "sim/base/random.h"
#include "tests/error_text.h"

namespace codiff::pipeline::drive {
namespace {

constexpr double kDt = 0.1;

// An object moving at constant velocity; its observations carry its index as the source id.
struct Mover {
  Eigen::Vector2d start;
  Eigen::Vector2d velocity;
  double yaw = 0.0;
  Eigen::Vector2d At(double t) const { return start + t * velocity; }
};

Observation Observe(const Mover& mover, int id, double t, double sigma, Rng* rng) {
  Observation o;
  o.center = mover.At(t) + sigma * Eigen::Vector2d(rng->Gaussian(), rng->Gaussian());
  o.yaw = mover.yaw;
  o.source_id = id;
  return o;
}

const Track* Find(const std::vector<Track>& tracks, int id) {
  for (const Track& track : tracks) {
    if (track.id == id) return &track;
  }
  return nullptr;
}

double WrapAngle(double angle) { return std::remainder(angle, 2.0 * M_PI); }

// With a process noise near 0 and a velocity prior 100x broader than the motion, the filter is the
// least-squares line through all k positions since birth, whose slope has
// σ_v = σ_m √(12 / (k (k² - 1))) / dt per axis (the regression slope on k evenly spaced times);
// 4 σ of it is the tolerance. The ids must never change.
TEST(Tracker, ConstantVelocityObjectsGetTheirVelocitiesWithinTheNoiseAndKeepTheirIds) {
  TrackerConfig config;
  config.process_noise = 1e-6;
  config.measurement_sigma = 0.3;
  Tracker tracker(config);
  const std::vector<Mover> movers{{{0.0, 0.0}, {10.0, 0.0}}, {{0.0, 20.0}, {-5.0, 3.0}}};
  Rng rng(20250101);
  std::map<int, int> track_of_mover;
  for (int tick = 0; tick < 80; ++tick) {
    const double t = tick * kDt;
    std::vector<Observation> observations;
    for (int m = 0; m < 2; ++m) observations.push_back(Observe(movers[m], m, t, 0.3, &rng));
    const std::vector<Track>& tracks = tracker.Update(t, observations);
    ASSERT_EQ(tracks.size(), 2u) << "tick " << tick;
    for (const Track& track : tracks) {
      const auto [it, inserted] = track_of_mover.emplace(track.source_id, track.id);
      EXPECT_EQ(it->second, track.id) << "mover " << track.source_id << " changed track";
      const int k = tick + 1;
      if (k < 40) continue;
      const double sigma_v = 0.3 * std::sqrt(12.0 / (k * (k * k - 1.0))) / kDt;
      const Eigen::Vector2d error = track.velocity - movers[track.source_id].velocity;
      EXPECT_LT(error.cwiseAbs().maxCoeff(), 4.0 * sigma_v) << "tick " << tick;
      EXPECT_TRUE(track.confirmed);
    }
  }
  EXPECT_EQ(track_of_mover.size(), 2u);
}

// At the defaults (q = 2 m²/s³, more than the straight motion needs), the filter's own covariance
// must cover its velocity error: within 4 σ on every axis once settled.
TEST(Tracker, DefaultConfigVelocityErrorsLieWithinTheFiltersCovariance) {
  Tracker tracker;
  const Mover mover{{5.0, -3.0}, {7.0, 4.0}};
  Rng rng(7);
  for (int tick = 0; tick < 100; ++tick) {
    const std::vector<Track>& tracks =
        tracker.Update(tick * kDt, {Observe(mover, 0, tick * kDt, 0.3, &rng)});
    ASSERT_EQ(tracks.size(), 1u);
    if (tick < 20) continue;
    const Track& track = tracks[0];
    for (int axis = 0; axis < 2; ++axis) {
      const double sigma = std::sqrt(track.covariance(2 + axis, 2 + axis));
      EXPECT_LT(sigma, 1.0);  // the steady state is 0.8 m/s (header of tracker.cpp)
      EXPECT_LT(std::fabs(track.velocity[axis] - mover.velocity[axis]), 4.0 * sigma);
    }
  }
}

// Two cars on paths crossing at 60° reach the crossing in the same tick. The constant-velocity
// prediction separates them again; wherever they are more than 3 m apart (over 10 σ of the
// noise), each track holds the observations of the car it started with.
TEST(Tracker, ObjectsCrossingPathsKeepTheirIds) {
  Tracker tracker;
  const Eigen::Vector2d crossing(25.0, 0.0);
  const double crossing_time = 2.5;
  const Eigen::Vector2d v_a(10.0, 0.0);
  const Eigen::Vector2d v_b = 10.0 * Eigen::Vector2d(std::cos(M_PI / 3), std::sin(M_PI / 3));
  const std::vector<Mover> movers{{crossing - crossing_time * v_a, v_a, 0.0},
                                  {crossing - crossing_time * v_b, v_b, M_PI / 3}};
  Rng rng(11);
  std::map<int, int> mover_of_track;
  for (int tick = 0; tick <= 60; ++tick) {
    const double t = tick * kDt;
    std::vector<Observation> observations;
    for (int m = 0; m < 2; ++m) observations.push_back(Observe(movers[m], m, t, 0.2, &rng));
    const std::vector<Track>& tracks = tracker.Update(t, observations);
    ASSERT_EQ(tracks.size(), 2u) << "tick " << tick;
    if ((movers[0].At(t) - movers[1].At(t)).norm() < 3.0) continue;
    for (const Track& track : tracks) {
      const auto [it, inserted] = mover_of_track.emplace(track.id, track.source_id);
      EXPECT_EQ(it->second, track.source_id) << "track " << track.id << " at tick " << tick;
    }
  }
  ASSERT_EQ(mover_of_track.size(), 2u);
  EXPECT_NE(mover_of_track.begin()->second, mover_of_track.rbegin()->second);
}

// Seen for 2 s, then missed for `misses` ticks, then seen again: whether the same track takes it.
struct CoastResult {
  bool alive_through_gap = true;
  double worst_coast_error = 0.0;  // m, coasted position against the truth
  int id_before = -1, id_after = -1;
};

CoastResult CoastThrough(int misses) {
  Tracker tracker;
  const Mover mover{{0.0, 0.0}, {8.0, 2.0}};
  Rng rng(3);
  CoastResult result;
  int tick = 0;
  for (; tick < 20; ++tick) tracker.Update(tick * kDt, {Observe(mover, 0, tick * kDt, 0.0, &rng)});
  result.id_before = tracker.tracks().at(0).id;
  for (int gap = 0; gap < misses; ++gap, ++tick) {
    const Track* track = Find(tracker.Update(tick * kDt, {}), result.id_before);
    if (track == nullptr) {
      result.alive_through_gap = false;
      continue;
    }
    EXPECT_EQ(track->misses, gap + 1);
    result.worst_coast_error =
        std::max(result.worst_coast_error, (track->position - mover.At(tick * kDt)).norm());
  }
  const auto& tracks = tracker.Update(tick * kDt, {Observe(mover, 0, tick * kDt, 0.0, &rng)});
  result.id_after = tracks.size() == 1 ? tracks[0].id : -1;
  return result;
}

// Fewer than max_misses (5) missed ticks: the track coasts along its velocity (the noise-free
// positions give it the velocity to well under 0.1 m/s, so 0.5 s of coasting stays within
// 0.05 m) and takes the object back under its id; exactly 5 is still coasting; 6 delete it and
// the object comes back as a new track.
TEST(Tracker, CoastsThroughFewerThanMaxMissesAndDeletesAfterMore) {
  ASSERT_EQ(TrackerConfig{}.max_misses, 5);
  for (const int misses : {1, 4, 5}) {
    const CoastResult r = CoastThrough(misses);
    EXPECT_TRUE(r.alive_through_gap) << misses;
    EXPECT_LT(r.worst_coast_error, 0.05) << misses;
    EXPECT_EQ(r.id_after, r.id_before) << misses;
  }
  const CoastResult r = CoastThrough(6);
  EXPECT_FALSE(r.alive_through_gap);
  EXPECT_NE(r.id_after, r.id_before);
  EXPECT_GT(r.id_after, r.id_before);  // ids are never reused
}

// One detection never confirms (confirm_hits = 3) and its tentative track dies after
// max_tentative_misses (1) + 1 misses; a steady object nearby is unaffected.
TEST(Tracker, ASingleSpuriousDetectionIsNeverConfirmed) {
  Tracker tracker;
  const Mover car{{0.0, 0.0}, {10.0, 0.0}};
  Rng rng(5);
  for (int tick = 0; tick < 30; ++tick) {
    std::vector<Observation> observations{Observe(car, 0, tick * kDt, 0.1, &rng)};
    if (tick == 10) {
      Observation ghost;
      ghost.center = {40.0, 15.0};
      ghost.source_id = 99;
      observations.push_back(ghost);
    }
    const std::vector<Track>& tracks = tracker.Update(tick * kDt, observations);
    for (const Track& track : tracks) {
      if (track.source_id == 99) {
        EXPECT_FALSE(track.confirmed) << "tick " << tick;
      }
    }
    EXPECT_EQ(tracks.size(), tick >= 10 && tick <= 11 ? 2u : 1u) << "tick " << tick;
  }
  EXPECT_EQ(tracker.Confirmed().size(), 1u);
}

// A settled parked car (gate radius about 1.7 m at the defaults) and, one tick, a box 1.8 m along
// it: outside the gate but on the car's footprint (half-length 2.25 m), so it is an outlier of that
// car, not a second car; 4 m to its side, off the footprint, it starts a track.
TEST(Tracker, AnOutlierOnATracksFootprintStartsNoTrack) {
  for (const double lateral : {0.0, 4.0}) {
    Tracker tracker;
    Observation parked;
    for (int tick = 0; tick < 20; ++tick) tracker.Update(tick * kDt, {parked});
    Observation outlier;
    outlier.center = {lateral == 0.0 ? 1.8 : 0.0, lateral};
    const std::vector<Track>& tracks = tracker.Update(20 * kDt, {outlier});
    ASSERT_FALSE(tracks.empty());
    EXPECT_EQ(tracks[0].misses, 1) << lateral;  // outside the gate either way
    EXPECT_EQ(tracks.size(), lateral == 0.0 ? 1u : 2u) << lateral;
  }
}

// Clutter: 3 detections a tick, uniform over 200 m x 200 m, for 20 s. A newborn's gate is 4.7 m
// in radius at its next tick and 3 m at the one after (0.17 % and 0.07 % of the area per
// detection): it takes two chance hits in a row to confirm, about 1e-5 per birth, so none of the
// ~600 births does; with confirm_hits = 1 every one would.
TEST(Tracker, ClutterNeverBecomesConfirmed) {
  Tracker tracker;
  Rng rng(17);
  int births = 0;
  for (int tick = 0; tick < 200; ++tick) {
    std::vector<Observation> clutter(3);
    for (Observation& o : clutter) {
      o.center = {200.0 * rng.Uniform() - 100.0, 200.0 * rng.Uniform() - 100.0};
      o.score = 0.5;
    }
    for (const Track& track : tracker.Update(tick * kDt, clutter)) {
      births = std::max(births, track.id);
      EXPECT_FALSE(track.confirmed) << "track " << track.id << " at tick " << tick;
    }
  }
  EXPECT_GT(births, 500);  // the clutter did start tracks
}

// A stopped car seen with 0.3 m of position noise, yaw noise of 0.05 rad and every 7th box
// turned around (a detector's front/back confusion): its velocity noise (about 0.8 m/s) must not
// turn it, nor must the reversed boxes. A heading taken from the velocity would wander over all
// angles.
TEST(Tracker, AStoppedObjectsHeadingDoesNotFlip) {
  Tracker tracker;
  const double yaw = 0.3;
  const Mover parked{{5.0, 5.0}, {0.0, 0.0}, yaw};
  Rng rng(23);
  double worst = 0.0;
  for (int tick = 0; tick < 300; ++tick) {
    Observation o = Observe(parked, 0, tick * kDt, 0.3, &rng);
    o.yaw = yaw + 0.05 * rng.Gaussian() + (tick % 7 == 3 ? M_PI : 0.0);
    const std::vector<Track>& tracks = tracker.Update(tick * kDt, {o});
    ASSERT_EQ(tracks.size(), 1u);
    worst = std::max(worst, std::fabs(WrapAngle(tracks[0].yaw - yaw)));
  }
  EXPECT_LT(worst, 0.15);
}

// A car whose boxes all point backwards: once its motion is clear, the track turns to it.
TEST(Tracker, AMovingObjectsHeadingFollowsItsMotionNotAReversedBox) {
  Tracker tracker;
  const Mover car{{0.0, 0.0}, {8.0, -6.0}, std::atan2(-6.0, 8.0) + M_PI};
  Rng rng(29);
  for (int tick = 0; tick < 40; ++tick) {
    tracker.Update(tick * kDt, {Observe(car, 0, tick * kDt, 0.3, &rng)});
  }
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_LT(std::fabs(WrapAngle(tracker.tracks()[0].yaw - std::atan2(-6.0, 8.0))), 0.05);
}

TEST(Tracker, SmoothsTheSizeTowardsTheBoxes) {
  Tracker tracker;
  Observation o;
  o.length = 4.0;
  o.width = 2.0;
  tracker.Update(0.0, {o});
  o.length = 5.0;
  const std::vector<Track>& tracks = tracker.Update(kDt, {o});
  ASSERT_EQ(tracks.size(), 1u);
  EXPECT_DOUBLE_EQ(tracks[0].length, 4.0 + 0.2 * 1.0);  // size_smoothing = 0.2
  EXPECT_DOUBLE_EQ(tracks[0].width, 2.0);
}

std::string ConfigError(void (*change)(TrackerConfig*)) {
  TrackerConfig config;
  change(&config);
  return ErrorText([&] { config.Validate("drive.yaml"); }, "");
}

TEST(Tracker, ConfigErrorsNameTheField) {
  EXPECT_EQ(ConfigError([](TrackerConfig*) {}), "");
  EXPECT_EQ(ConfigError([](TrackerConfig* c) { c->process_noise = 0.0; }),
            "drive.yaml: tracker field 'process_noise' must be positive and finite, got 0");
  EXPECT_EQ(ConfigError([](TrackerConfig* c) { c->gate = NAN; }),
            "drive.yaml: tracker field 'gate' must be positive and finite, got nan");
  EXPECT_EQ(ConfigError([](TrackerConfig* c) { c->confirm_hits = 0; }),
            "drive.yaml: tracker field 'confirm_hits' must be >= 1, got 0");
  EXPECT_EQ(ConfigError([](TrackerConfig* c) { c->max_misses = -1; }),
            "drive.yaml: tracker field 'max_misses' must be >= 0, got -1");
  EXPECT_EQ(ConfigError([](TrackerConfig* c) { c->min_birth_score = 1.5; }),
            "drive.yaml: tracker field 'min_birth_score' must be in [0, 1], got 1.5");
  EXPECT_EQ(ConfigError([](TrackerConfig* c) { c->yaw_smoothing = 0.0; }),
            "drive.yaml: tracker field 'yaw_smoothing' must be in (0, 1], got 0");
  TrackerConfig bad;
  bad.size_smoothing = 2.0;
  EXPECT_EQ(ErrorText([&] { Tracker tracker(bad); }),
            "tracker config: tracker field 'size_smoothing' must be in (0, 1], got 2");
}

TEST(Tracker, InputErrors) {
  Tracker tracker;
  tracker.Update(1.0, {});
  EXPECT_EQ(ErrorText([&] { tracker.Update(0.5, {}); }),
            "tracker: tick time must be finite and not before the previous tick (1 s), got 0.5");
  Observation o;
  o.width = 0.0;
  EXPECT_EQ(ErrorText([&] {
              tracker.Update(2.0, {Observation{}, o});
            }),
            "tracker: observation 1 must have a positive finite size, got 4.5 x 0");
  o = Observation{};
  o.center.x() = INFINITY;
  EXPECT_EQ(ErrorText([&] { tracker.Update(2.0, {o}); }),
            "tracker: observation 0 has a non-finite centre or yaw");
  o = Observation{};
  o.score = -0.1;
  EXPECT_EQ(ErrorText([&] { tracker.Update(2.0, {o}); }),
            "tracker: observation 0 score must be in [0, 1], got -0.1");
}

}  // namespace
}  // namespace codiff::pipeline::drive
