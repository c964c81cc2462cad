// OPV2V-format datasets: the fields OpenCOOD-family loaders read, handedness, and
// simulate -> write -> read round trips.
#include "pipeline/opv2v.h"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "lidar/lidar_world.h"
#include "lidar/pcd_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/traffic.h"

namespace codiff::pipeline {
namespace {
namespace fs = std::filesystem;

const std::string kScenarios = std::string(CODIFF_SOURCE_DIR) + "/scenarios";

std::string FreshDir(const std::string& name) {
  std::string dir = testing::TempDir() + "/opv2v_test_" + name;
  fs::remove_all(dir);
  return dir;
}

sim::Actor Box(int uid, double x, double y, double yaw) {
  sim::Actor a;
  a.uid = uid;
  a.id = std::to_string(uid);
  a.size = {4.8, 2.0, 1.6};
  a.center = {x, y, 0.8};
  a.yaw = yaw;
  a.speed = 10.0;
  return a;
}

// Two agents (a car and an RSU) seeing a few points of actors 7 and 8; actor 9 is seen by none.
CooperativeFrame SyntheticFrame() {
  CooperativeFrame frame;
  frame.tick = 42;
  frame.time = 100.2;
  frame.actors = {Box(3, 0, 0, 0.0), Box(7, 20, 5, M_PI / 2), Box(8, -15, 2, 0.25),
                  Box(9, 90, 90, 1.0)};
  AgentFrame car;
  car.id = 0;
  car.actor_uid = 3;
  car.lidar.position = {0, 0, 1.9};
  car.vehicle.position = {0, 0, 0};
  car.speed = 10.0;
  car.cloud.Add(20.0f, 5.0f, -1.0f, 0.5f, 3, 0.01f, 7);
  car.cloud.Add(-15.0f, 2.0f, -1.2f, 0.25f, 4, 0.02f, 8);
  car.cloud.Add(3.0f, 0.0f, -1.9f, 0.1f, 0, 0.03f, -1);
  AgentFrame rsu;
  rsu.id = -1;
  rsu.kind = sim::AgentKind::kRsu;
  rsu.lidar.position = {10, -10, 5.5};
  rsu.lidar.yaw = M_PI / 4;
  rsu.vehicle = rsu.lidar;
  rsu.cloud.Add(1.0f, 2.0f, -5.0f, 1.0f, 10, 0.05f, 7);
  frame.agents = {car, rsu};
  return frame;
}

sim::Scenario Intersection() { return sim::LoadScenario(kScenarios + "/intersection.yaml"); }

TEST(Carla, HandednessBothWays) {
  const CarlaPose c = ToCarla({1, 2, 3}, M_PI / 2);  // heading north in codiff's world
  EXPECT_DOUBLE_EQ(c.x, 1.0);
  EXPECT_DOUBLE_EQ(c.y, -2.0);
  EXPECT_DOUBLE_EQ(c.z, 3.0);
  EXPECT_DOUBLE_EQ(c.yaw_degrees, -90.0);  // CARLA's y points south of our north: yaw flips
  Eigen::Vector3d p;
  double yaw = 0.0;
  FromCarla(c, &p, &yaw);
  EXPECT_EQ(p, Eigen::Vector3d(1, 2, 3));
  EXPECT_DOUBLE_EQ(yaw, M_PI / 2);
  FromCarla({0, 0, 0, 180.0}, &p, &yaw);
  EXPECT_DOUBLE_EQ(yaw, M_PI);  // wrapped to (-pi, pi]
}

TEST(Opv2vWriter, FilesHaveTheFieldsOpenCoodReads) {
  const std::string root = FreshDir("fields");
  Opv2vWriter writer(root, "test", Intersection(), {});
  writer.Write(SyntheticFrame());
  const std::string dir = root + "/test/intersection";
  EXPECT_TRUE(fs::is_regular_file(dir + "/data_protocol.yaml"));
  EXPECT_TRUE(fs::is_regular_file(dir + "/world_000042.json"));
  const YAML::Node car = YAML::LoadFile(dir + "/0/000042.yaml");
  ASSERT_EQ(car["lidar_pose"].size(), 6u);
  EXPECT_DOUBLE_EQ(car["lidar_pose"][2].as<double>(), 1.9);
  EXPECT_DOUBLE_EQ(car["ego_speed"].as<double>(), 36.0);  // km/h
  EXPECT_FALSE(car["RSU"].as<bool>());
  ASSERT_EQ(car["true_ego_pos"].size(), 6u);
  ASSERT_EQ(car["predicted_ego_pos"].size(), 6u);
  // vehicles: the actors hit by >= 1 point (7 and 8), never itself (3), never unseen ones (9).
  const YAML::Node vehicles = car["vehicles"];
  ASSERT_EQ(vehicles.size(), 2u);
  const YAML::Node v7 = vehicles[7];
  ASSERT_TRUE(v7);
  EXPECT_FALSE(vehicles[3]);
  EXPECT_FALSE(vehicles[9]);
  EXPECT_DOUBLE_EQ(v7["location"][0].as<double>(), 20.0);
  EXPECT_DOUBLE_EQ(v7["location"][1].as<double>(), -5.0);  // left-handed
  EXPECT_DOUBLE_EQ(v7["location"][2].as<double>(), 0.0);   // ground
  EXPECT_DOUBLE_EQ(v7["center"][2].as<double>(), 0.8);     // to the box centre
  EXPECT_DOUBLE_EQ(v7["angle"][1].as<double>(), -90.0);    // degrees, flipped
  EXPECT_DOUBLE_EQ(v7["extent"][0].as<double>(), 2.4);     // half length
  EXPECT_DOUBLE_EQ(v7["extent"][1].as<double>(), 1.0);
  EXPECT_DOUBLE_EQ(v7["speed"].as<double>(), 36.0);
  const YAML::Node rsu = YAML::LoadFile(dir + "/-1/000042.yaml");
  EXPECT_TRUE(rsu["RSU"].as<bool>());
  EXPECT_DOUBLE_EQ(rsu["lidar_pose"][4].as<double>(), -45.0);
  // PCD: ASCII x y z rgb, intensity * 255 in the red byte (OpenCOOD reads colors[:, 0]).
  const std::string pcd = ReadFileOrThrow(dir + "/0/000042.pcd");
  EXPECT_NE(pcd.find("FIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\n"), std::string::npos);
  EXPECT_NE(pcd.find("DATA ascii\n20.0000 -5.0000 -1.0000 " +
                     std::to_string((128u << 16) | (128u << 8) | 128u) + "\n"),
            std::string::npos)
      << pcd;
}

void ExpectSameFrame(const CooperativeFrame& a, const CooperativeFrame& b) {
  EXPECT_EQ(a.tick, b.tick);
  ASSERT_EQ(a.actors.size(), b.actors.size());
  for (std::size_t i = 0; i < a.actors.size(); ++i) {
    EXPECT_EQ(a.actors[i].uid, b.actors[i].uid);
    EXPECT_EQ(a.actors[i].cls, b.actors[i].cls);
    EXPECT_TRUE(a.actors[i].center.isApprox(b.actors[i].center, 1e-12));
    EXPECT_TRUE(a.actors[i].size.isApprox(b.actors[i].size, 1e-12));
    EXPECT_NEAR(a.actors[i].yaw, b.actors[i].yaw, 1e-12);
  }
  ASSERT_EQ(a.agents.size(), b.agents.size());
  for (std::size_t k = 0; k < a.agents.size(); ++k) {
    const AgentFrame& x = a.agents[k];
    const AgentFrame& y = b.agents[k];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.kind, y.kind);
    EXPECT_EQ(x.actor_uid, y.actor_uid);
    EXPECT_TRUE(x.lidar.position.isApprox(y.lidar.position, 1e-12));
    EXPECT_NEAR(x.lidar.yaw, y.lidar.yaw, 1e-12);
    EXPECT_NEAR(x.speed, y.speed, 1e-12);
    ASSERT_EQ(x.cloud.size(), y.cloud.size());
    for (std::size_t i = 0; i < x.cloud.size(); ++i) {
      // Print precision of the ASCII PCD: half of 1e-4 m, plus the float rounding of the value
      // read back (2^-23 relative); 1/255 for intensity.
      auto tolerance = [](float v) { return 5e-5 + std::fabs(v) * 1.2e-7; };
      ASSERT_NEAR(x.cloud.x[i], y.cloud.x[i], tolerance(x.cloud.x[i]));
      ASSERT_NEAR(x.cloud.y[i], y.cloud.y[i], tolerance(x.cloud.y[i]));
      ASSERT_NEAR(x.cloud.z[i], y.cloud.z[i], tolerance(x.cloud.z[i]));
      ASSERT_NEAR(x.cloud.intensity[i], y.cloud.intensity[i], 0.5 / 255 + 1e-6);
    }
    EXPECT_EQ(x.cloud.label, y.cloud.label);
    EXPECT_EQ(x.cloud.ring, y.cloud.ring);
    EXPECT_EQ(x.cloud.time, y.cloud.time);
  }
}

TEST(Opv2v, SimulateWriteReadGivesTheSameFrames) {
  sim::Scenario scenario = Intersection();
  sim::Traffic traffic(scenario);
  lidar::LidarWorld lidar(scenario, traffic.roads(), traffic.seed());
  for (const bool binary : {false, true}) {
    SCOPED_TRACE(binary ? "binary" : "ascii");
    const std::string root = FreshDir(binary ? "round_trip_bin" : "round_trip");
    Opv2vWriter writer(root, "train", scenario, {binary});
    std::vector<CooperativeFrame> written;
    for (int i = 0; i < 2; ++i) {
      const sim::WorldState& world = traffic.Step();
      lidar.Update(world);
      std::vector<lidar::PointCloud> clouds;
      for (const sim::Agent& agent : world.agents) clouds.push_back(lidar.Scan(world, agent));
      written.push_back(MakeFrame(world, std::move(clouds)));
      writer.Write(written.back());
    }
    const std::vector<CooperativeFrame> read = ReadOpv2vScenario(writer.scenario_dir());
    ASSERT_EQ(read.size(), 2u);
    for (int i = 0; i < 2; ++i) ExpectSameFrame(written[i], read[i]);
  }
}

TEST(Opv2v, ReadsAPlainOpv2vTreeWithoutCodiffSideFiles) {
  const std::string root = FreshDir("plain");
  Opv2vWriter writer(root, "test", Intersection(), {});
  writer.Write(SyntheticFrame());
  const std::string dir = writer.scenario_dir();
  fs::remove(dir + "/world_000042.json");
  fs::remove(dir + "/0/000042_points.bin");
  fs::remove(dir + "/-1/000042_points.bin");
  const std::vector<CooperativeFrame> frames = ReadOpv2vScenario(dir);
  ASSERT_EQ(frames.size(), 1u);
  // Without the side file the actors are those the agents' files list: 7 and 8.
  ASSERT_EQ(frames[0].actors.size(), 2u);
  EXPECT_EQ(frames[0].actors[0].uid, 7);
  EXPECT_TRUE(frames[0].actors[0].center.isApprox(Eigen::Vector3d(20, 5, 0.8), 1e-12));
  EXPECT_NEAR(frames[0].actors[0].yaw, M_PI / 2, 1e-12);
  EXPECT_EQ(frames[0].agents[0].id, 0);   // the ego first
  EXPECT_EQ(frames[0].agents[1].id, -1);  // RSUs last
  EXPECT_EQ(frames[0].agents[0].cloud.label, std::vector<std::int32_t>(3, 0));
}

std::string ErrorOf(const std::string& dir) {
  try {
    ReadOpv2vScenario(dir);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(Opv2v, MalformedTreesNameTheFile) {
  const std::string root = FreshDir("bad");
  Opv2vWriter writer(root, "test", Intersection(), {});
  writer.Write(SyntheticFrame());
  const std::string dir = writer.scenario_dir();
  std::ofstream(dir + "/0/000042.yaml") << "lidar_pose: [1, 2\n";
  EXPECT_NE(ErrorOf(dir).find(dir + "/0/000042.yaml:2: malformed YAML"), std::string::npos)
      << ErrorOf(dir);
  // yaml-cpp would keep the first of two equal keys: a repeated key names both lines.
  std::ofstream(dir + "/0/000042.yaml")
      << "lidar_pose: [1, 2, 3, 0, 0, 0]\nlidar_pose: [0, 0, 0, 0, 0, 0]\n";
  EXPECT_EQ(ErrorOf(dir), dir + "/0/000042.yaml:2: duplicate key 'lidar_pose' (first on line 1)");
  std::ofstream(dir + "/0/000042.yaml")
      << "lidar_pose: [1, 2, 3, 0, 0, 0]\nvehicles:\n  7: {location: [0, 0, 0], center: [0, 0, 1], "
         "angle: [0, 0, 0], extent: [2, 1, 1]}\n  7: {location: [9, 9, 0], center: [0, 0, 1], "
         "angle: [0, 0, 0], extent: [2, 1, 1]}\n";
  EXPECT_EQ(ErrorOf(dir), dir + "/0/000042.yaml:4: duplicate key 'vehicles.7' (first on line 3)");
  std::ofstream(dir + "/0/000042.yaml") << "lidar_pose: [1, 2, 3]\n";
  EXPECT_EQ(ErrorOf(dir), dir + "/0/000042.yaml: 'lidar_pose': expected a list of 6 numbers");
  writer.Write(SyntheticFrame());
  fs::remove(dir + "/0/000042.pcd");
  EXPECT_EQ(ErrorOf(dir), dir + "/0/000042.pcd: missing (its YAML exists)");
  writer.Write(SyntheticFrame());
  fs::copy_file(dir + "/0/000042.yaml", dir + "/0/000043.yaml");
  EXPECT_EQ(ErrorOf(dir), dir + "/-1/000043.yaml: missing (agent 0 has frame 000043)");
  fs::remove(dir + "/0/000043.yaml");
  fs::remove(dir + "/0/000042.yaml");  // the ego's file: the error names the ego's folder
  EXPECT_EQ(ErrorOf(dir), dir + "/0/000042.yaml: missing (agent -1 has frame 000042)");
  EXPECT_THROW(Opv2vWriter(root, "training", Intersection(), {}), Error);
}

TEST(Opv2vWriter, ResumeFindsDamagedFrames) {
  const std::string root = FreshDir("damaged");
  Opv2vWriter writer(root, "test", Intersection(), {});
  const std::vector<int> ids{0, -1};
  EXPECT_EQ(writer.Check(42, ids), FrameState::kMissing);
  writer.Write(SyntheticFrame());
  EXPECT_EQ(writer.Check(42, ids), FrameState::kComplete);
  EXPECT_EQ(writer.Check(42, {0, -1, 1}), FrameState::kDamaged);  // an agent's files are absent
  const std::string dir = writer.scenario_dir();
  // A truncated PCD, a deleted side file, a flipped byte of the same size: each is damage.
  fs::resize_file(dir + "/0/000042.pcd", fs::file_size(dir + "/0/000042.pcd") - 3);
  EXPECT_EQ(writer.Check(42, ids), FrameState::kDamaged);
  writer.Write(SyntheticFrame());
  fs::remove(dir + "/-1/000042_points.bin");
  EXPECT_EQ(writer.Check(42, ids), FrameState::kDamaged);
  writer.Write(SyntheticFrame());
  std::string yaml = ReadFileOrThrow(dir + "/0/000042.yaml");
  yaml[yaml.size() / 2] ^= 1;
  std::ofstream(dir + "/0/000042.yaml", std::ios::binary) << yaml;
  EXPECT_EQ(writer.Check(42, ids), FrameState::kDamaged);
  writer.Write(SyntheticFrame());
  EXPECT_EQ(writer.Check(42, ids), FrameState::kComplete);
  std::ofstream(dir + "/world_000042.json") << "{";
  EXPECT_EQ(writer.Check(42, ids), FrameState::kDamaged);
}

std::string WriterError(const std::string& root, const sim::Scenario& scenario, bool binary) {
  try {
    Opv2vWriter(root, "test", scenario, {binary});
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(Opv2vWriter, ResumesOnlyTheRunThatStartedTheFolder) {
  const std::string root = FreshDir("other_run");
  sim::Scenario scenario = Intersection();
  Opv2vWriter(root, "test", scenario, {}).Write(SyntheticFrame());
  const std::string dir = root + "/test/intersection";
  scenario.frames += 10;  // more frames of the same run: resumed
  EXPECT_EQ(WriterError(root, scenario, false), "no error");
  sim::Scenario moved = scenario;  // the same files in a checkout at another path: resumed
  moved.network.plain.nodes =
      "/elsewhere/" + fs::path(moved.network.plain.nodes).filename().string();
  moved.network.plain.edges =
      "/elsewhere/" + fs::path(moved.network.plain.edges).filename().string();
  EXPECT_EQ(WriterError(root, moved, false), "no error");
  sim::Scenario renamed = scenario;
  renamed.network.plain.nodes += ".other";
  EXPECT_NE(WriterError(root, renamed, false).find(dir + ": holds frames of another scenario"),
            std::string::npos);
  sim::Scenario other_seed = scenario;
  other_seed.random_seed = 5;
  EXPECT_EQ(WriterError(root, other_seed, false),
            dir +
                ": holds frames of seed 11, this run has seed 5; use another --out or remove "
                "the folder");
  sim::Scenario other = scenario;
  other.demand.period = 0.25;
  EXPECT_NE(WriterError(root, other, false).find(dir + ": holds frames of another scenario"),
            std::string::npos);
  EXPECT_EQ(WriterError(root, scenario, true),
            dir +
                ": holds ascii PCDs, this run writes binary (--binary-pcd); use another --out "
                "or remove the folder");
}

// Frames whose data_protocol.yaml is gone (deleted with the manifest, say) may be of any seed:
// resuming into them, under this run's seed or another, could mix two runs' frames.
TEST(Opv2vWriter, RefusesFramesWithoutTheProtocolThatMadeThem) {
  const std::string root = FreshDir("no_protocol");
  Opv2vWriter(root, "test", Intersection(), {}).Write(SyntheticFrame());
  const std::string dir = root + "/test/intersection";
  fs::remove(dir + "/data_protocol.yaml");
  sim::Scenario other_seed = Intersection();
  other_seed.random_seed = 5;
  const std::string refused =
      dir +
      ": holds frames but no data_protocol.yaml saying which scenario and seed made them (this "
      "run could mix its frames with another run's); use another --out or remove the folder";
  EXPECT_EQ(WriterError(root, other_seed, false), refused);
  EXPECT_EQ(WriterError(root, Intersection(), false), refused);
  // Only the world file left is still a frame; a folder with none is started afresh.
  fs::remove_all(dir + "/0"), fs::remove_all(dir + "/-1");
  EXPECT_EQ(WriterError(root, Intersection(), false), refused);
  fs::remove(dir + "/world_000042.json");
  EXPECT_EQ(WriterError(root, other_seed, false), "no error");
}

TEST(Opv2v, RejectsNonFiniteAndNonPositiveBoxFields) {
  const std::string root = FreshDir("bad_boxes");
  Opv2vWriter writer(root, "test", Intersection(), {});
  const std::string dir = writer.scenario_dir();
  const std::string yaml = dir + "/0/000042.yaml";
  for (const auto& [from, to, expected] : std::vector<std::array<std::string, 3>>{
           {"extent: [2.4, 1.0, 0.8]", "extent: [2.4, -1, 0.8]",
            "'vehicles.7.extent': expected half sizes in (0, 50] m, got -1"},
           {"extent: [2.4, 1.0, 0.8]", "extent: [.nan, 1, 0.8]",
            "'vehicles.7.extent': expected finite numbers, got nan"},
           {"location: [20.0, -5.0, 0.0]", "location: [20, .inf, 0]",
            "'vehicles.7.location': expected finite numbers, got inf"},
       }) {
    writer.Write(SyntheticFrame());
    std::string text = ReadFileOrThrow(yaml);
    ASSERT_NE(text.find(from), std::string::npos) << text;
    text.replace(text.find(from), from.size(), to);
    std::ofstream(yaml) << text;
    EXPECT_EQ(ErrorOf(dir), yaml + ": " + expected);
  }
}

}  // namespace
}  // namespace codiff::pipeline
