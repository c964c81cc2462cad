// The LiDAR on real SUMO traffic: labels against ground truth, no self-hits, determinism.
#include "lidar/lidar_world.h"

#include <gtest/gtest.h>

#include <map>

#include "lidar/pcd_io.h"
#include "sim/traffic.h"

namespace codiff::lidar {
namespace {

const std::string kScenarios = std::string(CODIFF_SOURCE_DIR) + "/scenarios";

bool InsideBox(const Eigen::Vector3d& p, const sim::Actor& a, double margin) {
  const Eigen::Vector3d local =
      Eigen::AngleAxisd(-a.yaw, Eigen::Vector3d::UnitZ()) * (p - a.center);
  return (local.cwiseAbs() - 0.5 * a.size).maxCoeff() <= margin;
}

TEST(LidarWorld, IntersectionSweepsMatchGroundTruth) {
  sim::Scenario scenario = sim::LoadScenario(kScenarios + "/intersection.yaml");
  sim::Traffic traffic(scenario);
  LidarWorld lidar(scenario, traffic.roads(), traffic.seed());
  const sim::WorldState& world = traffic.Step();
  lidar.Update(world);
  std::map<int, const sim::Actor*> by_uid;
  for (const sim::Actor& a : world.actors) by_uid[a.uid] = &a;
  for (const sim::Agent& agent : world.agents) {
    SCOPED_TRACE(agent.id);
    const PointCloud cloud = lidar.Scan(world, agent);
    ASSERT_GT(cloud.size(), 20000u);
    const sim::Actor* carrier = world.FindActor(agent.actor_id);
    const double margin = 6 * lidar.scanner(agent.kind).sensor().range_noise;
    const Eigen::Isometry3d X_W_L = cloud.pose.ToIsometry();
    int actor_points = 0;
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      if (cloud.label[i] < 0) continue;
      ++actor_points;
      ASSERT_TRUE(carrier == nullptr || cloud.label[i] != carrier->uid) << "self hit";
      ASSERT_EQ(by_uid.count(cloud.label[i]), 1u);
      const Eigen::Vector3d p = X_W_L * Eigen::Vector3d(cloud.x[i], cloud.y[i], cloud.z[i]);
      ASSERT_TRUE(InsideBox(p, *by_uid[cloud.label[i]], margin));
    }
    EXPECT_GT(actor_points, 500);
  }
  // The same tick scanned again gives the same bytes.
  const std::string a = EncodePcd(lidar.Scan(world, world.agents[0]));
  const std::string b = EncodePcd(lidar.Scan(world, world.agents[0]));
  EXPECT_EQ(a, b);
}

}  // namespace
}  // namespace codiff::lidar
