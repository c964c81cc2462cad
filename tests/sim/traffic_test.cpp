// End-to-end checks of the traffic world against real SUMO (libsumo in-process, and TraCI to a
// sumo server started here on a loopback port).
#include "sim/traffic.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/process.h"
#include "sim/sumo_inputs.h"
#include "sim/traffic_stats.h"
#include "sim/world_state_json.h"

namespace codiff::sim {
namespace {

const std::string kScenarios = std::string(CODIFF_SOURCE_DIR) + "/scenarios";

Scenario Shipped(const std::string& name) {
  return LoadScenario(kScenarios + "/" + name + ".yaml");
}

std::string RunJsonl(const Scenario& scenario, int frames, std::int64_t seed = -1) {
  TrafficOptions options;
  options.seed = seed;
  Traffic traffic(scenario, options);
  std::string out;
  for (int i = 0; i < frames; ++i) out += ToJsonLine(traffic.Step()) + "\n";
  return out;
}

std::string ErrorOf(const Scenario& scenario, int frames = 1) {
  try {
    RunJsonl(scenario, frames);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

void ExpectConsistent(const WorldState& world, const Scenario& scenario) {
  ASSERT_FALSE(world.actors.empty());
  for (std::size_t i = 1; i < world.actors.size(); ++i) {
    ASSERT_LT(world.actors[i - 1].id, world.actors[i].id);
  }
  int vehicles = 0;
  for (const Agent& agent : world.agents) {
    if (agent.kind == AgentKind::kRsu) {
      EXPECT_LT(agent.id, 0);
      continue;
    }
    ++vehicles;
    const Actor* carrier = world.FindActor(agent.actor_id);
    ASSERT_NE(carrier, nullptr) << agent.actor_id;
    // The LiDAR sits mount.z above the ground under the carrier's box.
    EXPECT_NEAR(agent.lidar.position.z(),
                carrier->center.z() - carrier->size.z() / 2 + scenario.agents.mount.z, 1e-9);
  }
  EXPECT_LE(vehicles, scenario.agents.connected_vehicles);
  for (const Actor& actor : world.actors) {
    EXPECT_GT(actor.size.x(), 0.5);
    EXPECT_GE(actor.speed, 0.0);
    EXPECT_NEAR(actor.velocity.norm(), actor.speed, 1e-9);
  }
}

class ShippedScenario : public ::testing::TestWithParam<const char*> {};

TEST_P(ShippedScenario, Runs300TicksWithConsistentWorlds) {
  const Scenario scenario = Shipped(GetParam());
  Traffic traffic(scenario);
  TrafficStats stats(100.0, scenario.agents.comm_range);
  for (int i = 0; i < 300; ++i) {
    const WorldState& world = traffic.Step();
    ASSERT_EQ(world.tick, i);
    ASSERT_NO_FATAL_FAILURE(ExpectConsistent(world, scenario));
    EXPECT_EQ(world.agents.size(), scenario.agents.connected_vehicles + scenario.rsus.size());
    stats.Add(world);
  }
  std::printf("%s\n%s", GetParam(), stats.Report().c_str());
  if (std::string(GetParam()) == "dense_jam") {
    EXPECT_GE(stats.VehiclesNearEgo().median, 60.0);
  }
}

INSTANTIATE_TEST_SUITE_P(Scenarios, ShippedScenario,
                         ::testing::Values("intersection", "urban_grid", "highway", "dense_jam"));

TEST(Traffic, RsuSitsAtItsJunctionCornerFacingTheCentre) {
  const Scenario scenario = Shipped("intersection");
  Traffic traffic(scenario);
  const WorldState& world = traffic.Step();
  const Agent& rsu = world.agents.back();
  ASSERT_EQ(rsu.kind, AgentKind::kRsu);
  EXPECT_EQ(rsu.id, -1);
  // Junction C is at the origin of the hand-written network (netconvert keeps it there after
  // shifting the network by the offset to its south-west corner: +250 m on both axes).
  EXPECT_NEAR(rsu.lidar.position.x(), 250.0 - 14.0, 1.0);
  EXPECT_NEAR(rsu.lidar.position.y(), 250.0 - 14.0, 1.0);
  EXPECT_NEAR(rsu.lidar.position.z(), 5.5, 1e-9);
  EXPECT_NEAR(rsu.lidar.yaw, M_PI / 4, 1e-12);  // looking north-east, at the centre
}

TEST(Traffic, SameSeedIsByteIdenticalOtherSeedDiffers) {
  const Scenario scenario = Shipped("urban_grid");
  const std::string a = RunJsonl(scenario, 40);
  const std::string b = RunJsonl(scenario, 40);
  const std::string c = RunJsonl(scenario, 40, /*seed=*/scenario.random_seed + 1);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(SumoInputs, ARebuiltNetworkKeepsItsCachedRoutes) {
  // SUMO's tools head every .net.xml with a comment holding the date and their options: a network
  // built again (another day, another machine) must not change the routes' cache key.
  const Scenario scenario = Shipped("intersection");
  const std::string cache = testing::TempDir() + "/codiff_route_cache_test";
  std::filesystem::remove_all(cache);
  const SumoInputs first = PrepareSumoInputs(scenario, scenario.random_seed, cache);
  EXPECT_FALSE(first.routes_from_cache);
  std::string net = ReadFileOrThrow(first.net_file);
  const std::size_t date = net.find("generated on ");
  ASSERT_NE(date, std::string::npos);
  net.replace(date, 13, "generated on 1999-01-01, ");
  WriteFileAtomically(first.net_file, net);
  const SumoInputs again = PrepareSumoInputs(scenario, scenario.random_seed, cache);
  EXPECT_TRUE(again.network_from_cache);
  EXPECT_TRUE(again.routes_from_cache);
  EXPECT_EQ(again.route_file, first.route_file);
  std::filesystem::remove_all(cache);
}

// The position of junction `id` in a .net.xml.
Eigen::Vector2d JunctionPosition(const std::string& net, const std::string& id) {
  const std::size_t at = net.find("<junction id=\"" + id + "\"");
  if (at == std::string::npos) return {NAN, NAN};
  auto attribute = [&](const char* name) {
    const std::size_t start = net.find(std::string(" ") + name + "=\"", at) + 4;
    return std::stod(net.substr(start, net.find('"', start) - start));
  };
  return {attribute("x"), attribute("y")};
}

TEST(SumoInputs, ARotatedNetworkIsTheUnrotatedOneTurnedAboutTheOrigin) {
  Scenario scenario = Shipped("urban_grid");
  scenario.network.grid = {3, 3, 100, 100, 0};
  const std::string cache = testing::TempDir() + "/codiff_rotation_test";
  std::filesystem::remove_all(cache);
  const SumoInputs plain = PrepareSumoInputs(scenario, scenario.random_seed, cache);
  scenario.network.rotation_deg = 30.0;
  const SumoInputs turned = PrepareSumoInputs(scenario, scenario.random_seed, cache);
  ASSERT_NE(plain.net_file, turned.net_file);
  const std::string a = ReadFileOrThrow(plain.net_file), b = ReadFileOrThrow(turned.net_file);
  const Eigen::Rotation2Dd ccw(30.0 * M_PI / 180.0);
  for (const char* id : {"A0", "B1", "C2", "A2", "C0"}) {
    const Eigen::Vector2d expected = ccw * JunctionPosition(a, id);
    // netconvert writes positions to 0.01 m.
    EXPECT_NEAR((JunctionPosition(b, id) - expected).norm(), 0.0, 0.01) << id;
  }
  // The routes were built on the turned network.
  EXPECT_NE(ReadFileOrThrow(turned.route_file).find("<vehicle"), std::string::npos);
  std::filesystem::remove_all(cache);
}

TEST(Scenario, RotationBeyondAFullTurnIsAnError) {
  Scenario scenario = Shipped("urban_grid");
  scenario.network.rotation_deg = 400;
  try {
    Validate(scenario);
    FAIL() << "accepted rotation_deg 400";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'network.rotation_deg': expected degrees in [-360, 360]"),
              std::string::npos)
        << e.what();
  }
}

TEST(Traffic, TraciServerGivesTheSameWorldAsLibsumo) {
  Scenario scenario = Shipped("intersection");
  scenario.demand.warmup = 30;
  const std::string in_process = RunJsonl(scenario, 30);

  // A sumo server on a loopback port, started here as a user would start it.
  const SumoInputs inputs = PrepareSumoInputs(scenario, scenario.random_seed, DefaultCacheDir());
  const int port = FindFreeLoopbackPort();
  std::vector<std::string> command{"sumo"};
  for (const std::string& arg : SumoArguments(scenario, inputs, scenario.random_seed)) {
    command.push_back(arg);
  }
  command.insert(command.end(), {"--remote-port", std::to_string(port)});
  BackgroundProcess server(command);
  scenario.sumo.backend = "traci";
  scenario.sumo.port = port;
  EXPECT_EQ(RunJsonl(scenario, 30), in_process);

  // And a server that the TraCI backend starts itself (port 0).
  scenario.sumo.port = 0;
  EXPECT_EQ(RunJsonl(scenario, 30), in_process);
}

TEST(Traffic, TooManyConnectedVehiclesIsAnError) {
  Scenario scenario = Shipped("intersection");
  scenario.demand.warmup = 5;
  scenario.agents.connected_vehicles = 40;
  const std::string error = ErrorOf(scenario);
  EXPECT_NE(error.find("'agents.connected_vehicles': 40 connected vehicles requested but only"),
            std::string::npos)
      << error;
}

TEST(Traffic, UnknownRsuJunctionIsAnError) {
  Scenario scenario = Shipped("intersection");
  scenario.rsus[0].junction = "nowhere";
  const std::string error = ErrorOf(scenario);
  EXPECT_NE(error.find("'rsus[0].junction': no junction 'nowhere' in the network"),
            std::string::npos)
      << error;
}

TEST(Traffic, UnloadableNetworkIsAnError) {
  const std::string bad = testing::TempDir() + "/broken.net.xml";
  std::ofstream(bad) << "<net><edge id=\"e\" from=\"nowhere\"></net>\n";
  Scenario scenario = Shipped("intersection");
  scenario.network.kind = "file";
  scenario.network.file = bad;
  scenario.rsus.clear();
  const std::string error = ErrorOf(scenario);
  // SUMO's tools reject it while building the demand; the message names the file and the tool.
  EXPECT_NE(error.find("broken.net.xml"), std::string::npos) << error;
  EXPECT_NE(error.find("failed"), std::string::npos) << error;
}

TEST(Traffic, NoVehiclesAfterWarmupIsAnError) {
  Scenario scenario = Shipped("intersection");
  scenario.demand.warmup = 0;  // the first vehicle departs at 0 s but is inserted by step 1
  scenario.demand.period = 1000;
  scenario.demand.end = 1;
  scenario.demand.min_distance = 5000;  // no trip is that long: randomTrips finds none
  const std::string error = ErrorOf(scenario);
  EXPECT_NE(error.find("intersection"), std::string::npos) << error;
}

}  // namespace
}  // namespace codiff::sim
