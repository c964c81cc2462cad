// The closed-loop scenes against real SUMO (libsumo): each stages its typology as its header
// says, and SUMO's collision report is physical contact of the boxes.
#include "sim/typology.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "pipeline/bev_box.h"
#include "sim/base/error.h"
#include "sim/traffic.h"
#include "tests/error_text.h"

namespace codiff::sim {
namespace {

const std::string kDrive = std::string(CODIFF_SOURCE_DIR) + "/scenarios/drive/";

pipeline::Box3d BoxOf(const Actor& a) { return {a.center, a.size, a.yaw}; }

// The crossing with no gap, the ego driven blind at its drawn speed: the two meet in the
// junction. SUMO reports the collision at the first tick the boxes overlap, not before.
TEST(Typology, CrossingBlindMeetsTheFoeAndSumoReportsTheContact) {
  Scenario s = LoadScenario(kDrive + "crossing.yaml");
  s.drive.crossing->arrival_gap = {0.0, 0.0};
  Traffic traffic(s, {});
  const double speed = InitialEgoSpeed(*traffic.typology());
  int reported = -1, first_overlap = -1;
  for (int tick = 0; tick < 120 && reported < 0; ++tick) {
    const WorldState& world = traffic.Step();
    traffic.session().SetSpeed("ego", speed);
    const Actor* ego = world.FindActor("ego");
    const Actor* foe = world.FindActor("foe");
    ASSERT_TRUE(ego != nullptr && foe != nullptr) << tick;
    if (first_overlap < 0 && pipeline::BevIou(BoxOf(*ego), BoxOf(*foe)) > 0) first_overlap = tick;
    for (const SumoCollision& c : traffic.collisions()) {
      if (reported < 0) reported = tick;
      EXPECT_EQ(c.type, "junction");
      EXPECT_TRUE((c.collider == "ego" && c.victim == "foe") ||
                  (c.collider == "foe" && c.victim == "ego"));
    }
  }
  ASSERT_GE(reported, 0) << "no collision";
  // SUMO checks at the end of a step, on the positions the step reports: the same tick.
  EXPECT_EQ(reported, first_overlap);
}

// The truck keeps its speed and lane until it is cut_out s from the stopped car, then leaves
// for the other lane; the car never moves.
TEST(Typology, StoppedLeadTruckCutsOutAtItsDrawnTime) {
  const Scenario s = LoadScenario(kDrive + "stopped_lead.yaml");
  Traffic traffic(s, {});
  double cut_out = 0;
  for (const auto& [name, value] : traffic.typology()->drawn()) {
    if (name == "cut_out") cut_out = value;
  }
  double lane_y = 0, gap_at_change = -1;
  for (int tick = 0; tick < 80; ++tick) {
    const WorldState& world = traffic.Step();
    traffic.session().SetSpeed("ego", 0.0);  // out of the way
    const Actor* truck = world.FindActor("truck");
    const Actor* lead = world.FindActor("lead");
    ASSERT_TRUE(truck != nullptr && lead != nullptr);
    EXPECT_EQ(lead->speed, 0.0);
    if (tick == 0) lane_y = truck->center.y();
    const double gap =
        lead->center.x() - truck->center.x() - 0.5 * (lead->size.x() + truck->size.x());
    if (gap_at_change < 0 && std::abs(truck->center.y() - lane_y) > 1.0) gap_at_change = gap;
  }
  ASSERT_GT(gap_at_change, 0) << "the truck never changed lanes before the car";
  // It changes in the step after its gap fell below cut_out x speed: within one step's travel.
  const double speed = InitialEgoSpeed(*traffic.typology());
  EXPECT_LE(gap_at_change, cut_out * speed + 1e-6);
  EXPECT_GE(gap_at_change, cut_out * speed - 2 * speed * s.sumo.step);
  EXPECT_TRUE(traffic.collisions().empty());
}

// The left turn, the ego driven blind at its drawn speed: the truck stands at its stop line all
// along and the foe, in the through lane beside it, meets the ego in the junction.
TEST(Typology, LeftTurnTheTruckWaitsAndTheBlindEgoMeetsTheFoe) {
  const Scenario s = LoadScenario(kDrive + "left_turn.yaml");
  Traffic traffic(s, {});
  const double speed = InitialEgoSpeed(*traffic.typology());
  Eigen::Vector3d truck_start = Eigen::Vector3d::Zero();
  std::string hit;
  for (int tick = 0; tick < 120 && hit.empty(); ++tick) {
    const WorldState& world = traffic.Step();
    traffic.session().SetSpeed("ego", speed);
    const Actor* truck = world.FindActor("truck");
    ASSERT_NE(truck, nullptr);
    if (tick == 0) truck_start = truck->center;
    EXPECT_EQ(truck->speed, 0.0);
    EXPECT_LT((truck->center - truck_start).norm(), 1e-9);
    for (const SumoCollision& c : traffic.collisions()) {
      hit = c.collider == "ego" ? c.victim : c.collider;
    }
  }
  EXPECT_EQ(hit, "foe");
}

// A scene staged on a network without what it needs is refused where it starts, by name.
TEST(Typology, ASceneOnTheWrongNetworkIsNamed) {
  Scenario s = LoadScenario(kDrive + "crossing.yaml");
  s.drive.typology = "left_turn";
  s.drive.crossing.reset();
  const std::string error = ErrorText([&] { Traffic traffic(s, {}); });
  EXPECT_NE(error.find("crossing.yaml: 'drive.typology' left_turn: edge 'EC' has no vehicle lane 1 "
                       "(the scene needs its own network: scenarios/networks/left_turn.*.xml)"),
            std::string::npos)
      << error;
}

// Followers that would start before the ego's first edge are refused by name, not half placed.
TEST(Typology, FollowersThatDoNotFitBehindTheEgoAreNamed) {
  Scenario s = LoadScenario(kDrive + "pull_out.yaml");
  s.drive.followers = 2;
  s.drive.follower_headway = 5;
  s.agents.connected_vehicles = 3;
  s.agents.ids.insert(s.agents.ids.end(), {"follower_1", "follower_2"});
  Validate(s);
  const std::string error = ErrorText([&] { Traffic traffic(s, {}); });
  EXPECT_NE(error.find("pull_out.yaml: 'drive.followers': 2 followers at follower_headway 5 s do "
                       "not fit behind the ego, whose front starts 30 m into edge 'AB'"),
            std::string::npos)
      << error;
}

// The car leaves the row once the ego is time_to_reach s from it (within a step's travel), and
// it takes about lane_change s to get across; the vans never move.
TEST(Typology, PullOutTheCarSetsOffAtItsDrawnTime) {
  const Scenario s = LoadScenario(kDrive + "pull_out.yaml");
  Traffic traffic(s, {});
  double time_to_reach = 0;
  for (const auto& [name, value] : traffic.typology()->drawn()) {
    if (name == "time_to_reach") time_to_reach = value;
  }
  const double speed = InitialEgoSpeed(*traffic.typology());
  double lane_y = 0, gap_at_start = -1;
  int started = -1, across = -1;
  for (int tick = 0; tick < 150 && across < 0; ++tick) {
    const WorldState& world = traffic.Step();
    traffic.session().SetSpeed("ego", speed);
    const Actor* ego = world.FindActor("ego");
    const Actor* puller = world.FindActor("puller");
    ASSERT_TRUE(ego != nullptr && puller != nullptr);
    for (const Actor& a : world.actors) {
      if (a.id.rfind("parked_", 0) == 0) {
        EXPECT_EQ(a.speed, 0.0) << a.id;
      }
    }
    if (tick == 0) lane_y = puller->center.y();
    const double moved = std::abs(puller->center.y() - lane_y);
    if (started < 0 && (moved > 1e-6 || puller->speed > 0)) {
      started = tick;
      gap_at_start =
          puller->center.x() - ego->center.x() - 0.5 * (puller->size.x() + ego->size.x());
    }
    if (moved > 3.2 - 1e-6) across = tick;  // a lane's width over
  }
  ASSERT_GE(started, 0) << "the car never set off";
  EXPECT_LE(gap_at_start, time_to_reach * speed + 1e-6);
  EXPECT_GE(gap_at_start, time_to_reach * speed - 2 * speed * s.sumo.step);
  ASSERT_GT(across, 0) << "the car never got across";
  const double lane_change = s.drive.pull_out->lane_change;
  EXPECT_NEAR((across - started) * s.sumo.step, lane_change, 2 * s.sumo.step);
}

std::string ErrorOf(const std::string& yaml) {
  return ErrorText([&] { ParseScenario(yaml, "d.yaml", kDrive); });
}

TEST(Typology, ASceneIsCheckedWhereItEnters) {
  const std::string base =
      "name: d\nnetwork: {kind: plain, plain: {nodes: ../networks/crossing.nod.xml, edges: "
      "../networks/crossing.edg.xml}}\ndemand: {period: 0, warmup: 0}\nsumo: {time_to_teleport: "
      "-1}\nagents: {connected_vehicles: 1, ids: [ego]}\n";
  EXPECT_EQ(ErrorOf(base + "drive: {typology: crossing}\n"), "no error");
  EXPECT_EQ(ErrorOf(base + "drive: {typology: merge}\n"),
            "d.yaml: 'drive.typology': expected one of stopped_lead | crossing | left_turn | "
            "pull_out, got 'merge'");
  EXPECT_EQ(ErrorOf(base + "drive: {typology: left_turn, pull_out: {parked: 4}}\n"),
            "d.yaml: 'drive.pull_out': expected no settings of another typology than "
            "drive.typology (left_turn)");
  EXPECT_EQ(ErrorOf(base + "drive: {typology: pull_out, pull_out: {parked: 1}}\n"),
            "d.yaml: 'drive.pull_out.parked': expected 2..20 trucks");
  EXPECT_EQ(ErrorOf(base + "drive: {typology: left_turn, left_turn: {ego_speed: [9]}}\n"),
            "d.yaml: 'drive.left_turn.ego_speed': expected [low, high] with 1.0 <= low <= high "
            "<= 20.0");
  EXPECT_EQ(ErrorOf(base + "drive: {typology: crossing, stopped_lead: {cut_out: [1, 2]}}\n"),
            "d.yaml: 'drive.stopped_lead': expected no settings of another typology than "
            "drive.typology (crossing)");
  EXPECT_EQ(ErrorOf(base + "drive: {typology: crossing, crossing: {foe_speed: [14, 11]}}\n"),
            "d.yaml: 'drive.crossing.foe_speed': expected [low, high] with 1.0 <= low <= high <= "
            "30.0");
  EXPECT_EQ(ErrorOf(base + "drive: {typology: crossing, crossing: {speed: [1, 2]}}\n"),
            "d.yaml:6: unknown key 'drive.crossing.speed' (allowed here: ego_speed, foe_speed, "
            "arrival_gap, ego_distance, building_setback)");
  EXPECT_EQ(ErrorOf(base + "drive: {typology: crossing, followers: 1}\n"),
            "d.yaml: 'agents.ids': expected every vehicle the planner drives among the connected "
            "ones ('follower_1' is missing; drive.followers: 1)");
  EXPECT_EQ(ErrorOf(base + "drive: {typology: crossing, followers: 4}\n"),
            "d.yaml: 'drive.followers': expected 0..3 cars");
  EXPECT_EQ(ErrorOf(base + "drive: {typology: crossing, follower_headway: 0.1}\n"),
            "d.yaml: 'drive.follower_headway': expected 0.3..5 s");
  EXPECT_EQ(ErrorOf("name: d\nnetwork: {kind: grid}\ndemand: {period: 0, warmup: 0}\nsumo: "
                    "{time_to_teleport: -1}\ndrive: {typology: crossing}\n"),
            "d.yaml: 'agents.ids': expected the scene's connected vehicles by name, 'ego' first");
}

}  // namespace
}  // namespace codiff::sim
