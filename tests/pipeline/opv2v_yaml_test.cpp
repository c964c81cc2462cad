// One OPV2V agent YAML parsed from text: the conventions it reads and the errors it names.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "pipeline/opv2v.h"
#include "sim/base/error.h"

namespace codiff::pipeline {
namespace {

std::string ErrorOf(const std::string& text, int id = 0) {
  std::map<int, sim::Actor> actors;
  try {
    ParseOpv2vAgentYaml(text, "cav/000000.yaml", id, &actors);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(Opv2vAgentYaml, ReadsPosesKindSpeedAndVehicles) {
  const std::string text =
      "lidar_pose: [10, 20, 1.9, 0, 90, 0]\n"
      "ego_speed: 36\n"
      "vehicles:\n"
      "  7: {angle: [0, 0, 0], center: [0, 0, 0.75], extent: [2.5, 1, 0.75],\n"
      "      location: [15, 20, 0], speed: 18}\n";
  std::map<int, sim::Actor> actors;
  const AgentFrame agent = ParseOpv2vAgentYaml(text, "cav/000000.yaml", 3, &actors);
  EXPECT_EQ(agent.kind, sim::AgentKind::kVehicle);
  EXPECT_EQ(agent.actor_uid, 3);
  EXPECT_DOUBLE_EQ(agent.lidar.position.y(), -20.0);  // CARLA's y is flipped
  EXPECT_NEAR(agent.lidar.yaw, -M_PI / 2, 1e-12);
  EXPECT_DOUBLE_EQ(agent.speed, 10.0);                      // km/h -> m/s
  EXPECT_EQ(agent.vehicle.position, agent.lidar.position);  // no true_ego_pos: the LiDAR's
  ASSERT_EQ(actors.count(7), 1u);
  EXPECT_EQ(actors.at(7).size, Eigen::Vector3d(5, 2, 1.5));
  EXPECT_TRUE(agent.cloud.x.empty());
  EXPECT_EQ(
      ParseOpv2vAgentYaml("lidar_pose: [0, 0, 5, 0, 0, 0]\nRSU: true\n", "rsu.yaml", 2, &actors)
          .kind,
      sim::AgentKind::kRsu);
}

// Regression (found by tests/fuzz/opv2v_fuzz): a vehicle entry that is not a mapping escaped as a
// yaml-cpp exception instead of an error naming the file.
TEST(Opv2vAgentYaml, MalformedFilesAreErrorsNamingTheField) {
  const std::string pose = "lidar_pose: [0, 0, 1.9, 0, 0, 0]\n";
  EXPECT_EQ(ErrorOf(pose + "vehicles:\n  2:\n     400.0\n"),
            "cav/000000.yaml: 'vehicles.2': expected a mapping");
  EXPECT_EQ(ErrorOf(pose + "vehicles:\n  2: [1, 2]\n"),
            "cav/000000.yaml: 'vehicles.2': expected a mapping");
  EXPECT_EQ(ErrorOf(pose + "vehicles: [1]\n"), "cav/000000.yaml: 'vehicles': expected a mapping");
  EXPECT_EQ(ErrorOf("lidar_pose: [0, 0]\n"),
            "cav/000000.yaml: 'lidar_pose': expected a list of 6 numbers");
  EXPECT_EQ(ErrorOf("[1, 2]\n"), "cav/000000.yaml: expected a mapping");
  EXPECT_NE(ErrorOf("lidar_pose: [0, 0\n").find("cav/000000.yaml:2: malformed YAML"),
            std::string::npos);
}

// Regression: RSU, ego_speed and a vehicle's speed were read with a fallback default, so a value
// of the wrong type ("RSU: maybe", "ego_speed: [1, 2]") became false or 0 without a word.
TEST(Opv2vAgentYaml, ScalarsOfTheWrongTypeAreErrorsNamingTheFieldAndType) {
  const std::string pose = "lidar_pose: [0, 0, 1.9, 0, 0, 0]\n";
  EXPECT_EQ(ErrorOf(pose + "RSU: maybe\n"),
            "cav/000000.yaml:2: 'RSU': expected true or false, got 'maybe'");
  EXPECT_EQ(ErrorOf(pose + "RSU: [true]\n"),
            "cav/000000.yaml:2: 'RSU': expected true or false, got a non-scalar");
  EXPECT_EQ(ErrorOf(pose + "ego_speed: [1, 2]\n"),
            "cav/000000.yaml:2: 'ego_speed': expected a number, got a non-scalar");
  EXPECT_EQ(ErrorOf(pose + "ego_speed: fast\n"),
            "cav/000000.yaml:2: 'ego_speed': expected a number, got 'fast'");
  EXPECT_EQ(ErrorOf(pose + "ego_speed: .nan\n"),
            "cav/000000.yaml:2: 'ego_speed': expected a finite number, got '.nan'");
  EXPECT_EQ(
      ErrorOf(pose + "vehicles:\n  4: {angle: [0, 0, 0], center: [0, 0, 0], extent: [1, 1, 1],\n"
                     "      location: [0, 0, 0], speed: {km: 3}}\n"),
      "cav/000000.yaml:4: 'vehicles.4.speed': expected a number, got a non-scalar");
  // The right types still read: RSU false keeps a vehicle a vehicle.
  std::map<int, sim::Actor> actors;
  EXPECT_EQ(ParseOpv2vAgentYaml(pose + "RSU: false\nego_speed: 7.2\n", "v.yaml", 1, &actors).kind,
            sim::AgentKind::kVehicle);
}

}  // namespace
}  // namespace codiff::pipeline
