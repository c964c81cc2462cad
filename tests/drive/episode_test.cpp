// Closed-loop episodes against real SUMO and the LiDAR (pipeline/drive/episode.h): with perfect
// perception the planner stops behind the stopped car and yields at the junction; fed nothing,
// the same planner crashes in both scenes (so the checks can fail); the same seed gives the same
// episode.
#include "pipeline/drive/episode.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "pipeline/drive/path.h"
#include "pipeline/drive/report.h"
#include "sim/scenario.h"
#include "sim/traffic.h"
#include "tests/error_text.h"

namespace codiff::pipeline::drive {
namespace {

const std::string kDrive = std::string(CODIFF_SOURCE_DIR) + "/scenarios/drive/";

EpisodeResult Episode(const sim::Scenario& s, const std::string& source, std::int64_t seed = 1) {
  return RunEpisode(s, seed, ParseSource(source, "test"), {}, {});
}

TEST(DriveEpisode, StoppedLeadTheOracleStopsBehindAndTheBlindCrash) {
  const sim::Scenario s = sim::LoadScenario(kDrive + "stopped_lead.yaml");
  const EpisodeResult oracle = Episode(s, "truth-all");
  EXPECT_FALSE(oracle.collided) << oracle.collided_with;
  EXPECT_GT(oracle.min_distance, 0.5);  // stopped short of the car, not on it
  // SUMO bounds the commanded braking by the ego's deceleration, raised to its class's
  // emergency one (9 m/s² for a passenger car): the realised one cannot exceed it.
  EXPECT_LE(oracle.max_deceleration, 9.0 + 1e-6);
  EXPECT_GT(oracle.route_completion, 0.9);  // it drove up to the car
  // The car stands 160 m ahead, beyond the oracle's 120 m (LiDAR to centre): its track is
  // confirmed at the 3rd tick in reach, two 0.1 s ticks at ≤ 26 m/s (5.2 m) later; the box
  // distance is the centre one less the two half lengths (≤ 2.5 m each) and the LiDAR's offset.
  EXPECT_GT(oracle.first_tracked_time, 1.0);
  EXPECT_LE(oracle.first_tracked_distance, 120.0);
  EXPECT_GE(oracle.first_tracked_distance, 120.0 - 5.2 - 5.0 - 3.0);
  const EpisodeResult blind = Episode(s, "blind");
  EXPECT_TRUE(std::isinf(blind.first_tracked_time));  // given nothing, warned of nothing
  EXPECT_TRUE(blind.collided);
  EXPECT_EQ(blind.collided_with, "lead");
  EXPECT_EQ(blind.end, "collision");
  EXPECT_EQ(blind.min_distance, 0.0);
}

TEST(DriveEpisode, CrossingTheOracleYieldsAndTheBlindCrash) {
  sim::Scenario s = sim::LoadScenario(kDrive + "crossing.yaml");
  s.drive.crossing->arrival_gap = {0.0, 0.0};  // both due at the junction at once
  const EpisodeResult oracle = Episode(s, "truth-all");
  EXPECT_FALSE(oracle.collided) << oracle.collided_with;
  EXPECT_EQ(oracle.end, "completed");  // it crossed once the foe had passed
  const EpisodeResult blind = Episode(s, "blind");
  EXPECT_TRUE(blind.collided);
  EXPECT_EQ(blind.collided_with, "foe");
}

// Turning left across the oncoming through lane, the oracle waits for the foe the truck hides
// and then turns; fed nothing, the ego turns into it.
TEST(DriveEpisode, LeftTurnTheOracleWaitsForTheHiddenFoeAndTheBlindCrash) {
  const sim::Scenario s = sim::LoadScenario(kDrive + "left_turn.yaml");
  const EpisodeResult oracle = Episode(s, "truth-all");
  EXPECT_FALSE(oracle.collided) << oracle.collided_with;
  EXPECT_EQ(oracle.end, "completed");
  const EpisodeResult blind = Episode(s, "blind");
  EXPECT_TRUE(blind.collided);
  EXPECT_EQ(blind.collided_with, "foe");
}

// The ego's conflicts at the junction it turns or crosses at: one lies on the foe's lane (its
// straight line through the junction), where the two can meet.
TEST(DriveEpisode, JunctionConflictsLieOnTheFoesLane) {
  for (const std::string scene : {"crossing.yaml", "left_turn.yaml"}) {
    sim::Traffic traffic(sim::LoadScenario(kDrive + scene), {});
    const sim::WorldState& world = traffic.Step();
    const sim::Actor* foe = world.FindActor("foe");
    ASSERT_NE(foe, nullptr) << scene;
    const Path path(traffic.session().RouteAhead("ego"), scene);
    const std::vector<ConflictPoint> conflicts = JunctionConflicts(path, traffic.roads());
    const Eigen::Vector2d heading(std::cos(foe->yaw), std::sin(foe->yaw));
    double nearest = 1e9;
    for (const ConflictPoint& c : conflicts) {
      const Eigen::Vector2d d = c.point - foe->center.head<2>();
      nearest = std::min(nearest, std::abs(heading.x() * d.y() - heading.y() * d.x()));
      EXPECT_NEAR(path.Project(c.point).lateral, 0.0, 1e-6) << scene;  // on the path
    }
    // SUMO's lanes are straight through a junction to within centimetres here.
    EXPECT_LT(nearest, 0.05) << scene << ": " << conflicts.size() << " conflicts";
  }
}

// The planner drives the ego's followers too (drive.followers), each on its own perception: with
// the oracle all three stop in a queue behind the stopped car. Fed nothing, a blind ego that
// clears the crossing just before the foe leaves its first follower to be the one hit, and that
// collision ends the episode as the ego's would.
TEST(DriveEpisode, FollowersAreThePlannersAndTheirCollisionsCount) {
  const EpisodeResult queue =
      Episode(sim::LoadScenario(kDrive + "stopped_lead_followers.yaml"), "truth-all");
  EXPECT_FALSE(queue.collided) << queue.collider << " with " << queue.collided_with;
  ASSERT_EQ(queue.controlled.size(), 3u);
  EXPECT_EQ(queue.controlled[2].id, "follower_2");
  for (const ControlledOutcome& c : queue.controlled) {
    EXPECT_EQ(c.planned_ticks, queue.controlled[0].planned_ticks) << c.id;  // every tick
    EXPECT_LT(c.final_speed, 0.5) << c.id;              // queued: IDM creeps up to its gap
    EXPECT_LE(c.max_deceleration, 9.0 + 1e-6) << c.id;  // the class's emergency bound
  }
  EXPECT_GT(queue.controlled[0].planned_ticks, 100);
  sim::Scenario s = sim::LoadScenario(kDrive + "crossing.yaml");
  s.drive.crossing->arrival_gap = {1.3, 1.3};  // the foe arrives as the follower does
  s.drive.followers = 1;
  s.agents.connected_vehicles = 2;
  s.agents.ids.push_back("follower_1");
  sim::Validate(s);
  const EpisodeResult blind = Episode(s, "blind");
  EXPECT_EQ(blind.end, "collision");
  EXPECT_EQ(blind.collider, "follower_1");
  EXPECT_EQ(blind.collided_with, "foe");
  EXPECT_EQ(Episode(s, "truth-all").collided, false);
}

// Inside the junction (on its internal lanes, where SUMO lists no best lanes) the route ahead
// still runs to the route's end, as it did before the junction: otherwise the planner loses its
// conflict points and leaders for as long as the ego is in the junction.
TEST(DriveEpisode, TheRouteAheadInsideTheJunctionRunsToTheRoutesEnd) {
  for (const std::string scene : {"crossing.yaml", "left_turn.yaml"}) {
    sim::Scenario s = sim::LoadScenario(kDrive + scene);
    s.drive.crossing.reset(), s.drive.left_turn.reset();
    sim::Traffic traffic(s, {});
    traffic.Step();  // the scene's vehicles enter
    const std::vector<Eigen::Vector2d> route = traffic.session().RouteAhead("ego");
    ASSERT_GE(route.size(), 2u) << scene;
    const Eigen::Vector2d end = route.back();
    const auto junction =
        std::find_if(traffic.roads().junctions.begin(), traffic.roads().junctions.end(),
                     [](const sim::JunctionGeometry& j) { return j.id == "C"; });
    ASSERT_NE(junction, traffic.roads().junctions.end());
    int inside = 0;
    for (int tick = 0; tick < 150; ++tick) {
      traffic.session().SetSpeed("ego", 8.0);
      const sim::Actor* ego = traffic.Step().FindActor("ego");
      if (ego == nullptr) break;
      if ((ego->center.head<2>() - junction->center).norm() > 8.0) continue;
      ++inside;
      const std::vector<Eigen::Vector2d> ahead = traffic.session().RouteAhead("ego");
      ASSERT_FALSE(ahead.empty()) << scene << " tick " << tick;
      EXPECT_LT((ahead.back() - end).norm(), 1e-6) << scene << " tick " << tick;
    }
    EXPECT_GT(inside, 5) << scene;  // it was in the junction, at 8 m/s, for about 2 s
  }
}

TEST(DriveEpisode, TheSameSeedGivesTheSameEpisode) {
  const sim::Scenario s = sim::LoadScenario(kDrive + "crossing.yaml");
  const auto json = [&](std::int64_t seed) {
    EpisodeResult r = Episode(s, "truth-visible", seed);
    r.wall_seconds = 0;  // the machine's, not the episode's
    return MakeDriveReport({r}, {}, "", {}).Json();
  };
  const std::string first = json(2);
  EXPECT_EQ(first, json(2));
  EXPECT_NE(first, json(3));  // another seed draws other speeds
}

TEST(DriveEpisode, BadSourcesAreNamed) {
  EXPECT_EQ(ErrorText([] { ParseSource("/pcm", "--sources"); }),
            "--sources: '/pcm': expected truth-all | truth-visible | blind | none | "
            "METHOD[+late]/ALIGNER");
  EXPECT_NE(ErrorText([] { ParseSource("late/pmc", "--sources"); }).find("pmc"), std::string::npos);
  EXPECT_NE(ErrorText([] { ParseSource("lat", "--sources"); })
                .find("--sources: 'lat': no method 'lat' (expected truth-all | truth-visible | "
                      "blind | METHOD[+late][/ALIGNER], METHOD one of none | late"),
            std::string::npos);
  EXPECT_EQ(ParseSource("late/pcm", "x").Name(), "late/pcm");
  EXPECT_EQ(ParseSource("none", "x").Name(), "none");
  // +late: late fusion beyond a grid method's reach, so the run holds late as well.
  const PerceptionSource far = ParseSource("coalign+late/pcm", "x");
  EXPECT_EQ(far.method, "coalign");
  EXPECT_TRUE(far.late_beyond_grid);
  EXPECT_EQ(far.Name(), "coalign+late/pcm");
  EXPECT_EQ(far.RunMethods(), (std::vector<std::string>{"coalign", "late"}));
  EXPECT_EQ(ParseSource("early+late", "x").Name(), "early+late/none");
  EXPECT_EQ(ErrorText([] { ParseSource("late+late", "--sources"); }),
            "--sources: 'late+late': +late adds late fusion's boxes beyond the grid of a method "
            "that fuses feature maps or points; 'late' fuses neither");
  EXPECT_NE(ErrorText([] { ParseSource("+late", "--sources"); }).find("no method '+late'"),
            std::string::npos);
}

TEST(DriveReport, WilsonIntervalsAreTheTextbookOnes) {
  // Wilson's interval for 0/10 is [0, z²/(n + z²)] = [0, 0.2775]; for 5/10, 0.5 ± 0.2634.
  const Proportion none = WilsonInterval(0, 10);
  EXPECT_NEAR(none.high, 3.8415 / 13.8415, 1e-4);
  EXPECT_EQ(none.low, 0.0);
  const Proportion half = WilsonInterval(5, 10);
  EXPECT_NEAR(half.low, 0.2366, 1e-4);
  EXPECT_NEAR(half.high, 0.7634, 1e-4);
}

}  // namespace
}  // namespace codiff::pipeline::drive
