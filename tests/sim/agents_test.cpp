#include "sim/agents.h"

#include <gtest/gtest.h>

#include <cmath>

#include "sim/base/error.h"

namespace codiff::sim {
namespace {

Actor Car(const std::string& id, double x, double y, ActorClass cls = ActorClass::kCar) {
  Actor a;
  a.id = id;
  a.cls = cls;
  a.center = {x, y, 0.75};
  a.size = {5, 1.8, 1.5};
  return a;
}

AgentsConfig Config(int k, const std::string& selection, const std::string& replacement) {
  AgentsConfig c;
  c.connected_vehicles = k;
  c.selection = selection;
  c.replacement = replacement;
  c.comm_range = 70;
  return c;
}

TEST(AgentSelector, ClusterTakesTheEgosNearestEligibleVehicles) {
  // A line of cars 10 m apart and a truck right next to each of them: trucks are not eligible.
  std::vector<Actor> actors;
  for (int i = 0; i < 10; ++i) {
    actors.push_back(Car("c" + std::to_string(i), 10.0 * i, 0));
    actors.push_back(Car("t" + std::to_string(i), 10.0 * i, 3, ActorClass::kTruck));
  }
  std::sort(actors.begin(), actors.end(), [](auto& a, auto& b) { return a.id < b.id; });
  AgentSelector selector(Config(3, "cluster", "on_leave"), 99, "s.yaml");
  const std::vector<Agent> agents = selector.Update(actors);
  ASSERT_EQ(agents.size(), 3u);
  const Actor* ego = nullptr;
  for (const Actor& a : actors) {
    if (a.id == agents[0].actor_id) ego = &a;
  }
  ASSERT_NE(ego, nullptr);
  for (const Agent& agent : agents) {
    EXPECT_EQ(agent.actor_id[0], 'c');
    const Actor* actor = nullptr;
    for (const Actor& a : actors) {
      if (a.id == agent.actor_id) actor = &a;
    }
    // Three cars within 10 m of the ego exist only if it is not at an end; 20 m bounds both.
    EXPECT_LE(std::fabs(actor->center.x() - ego->center.x()), 20.0 + 1e-9);
  }
  EXPECT_EQ(agents[0].id, 0);
  EXPECT_EQ(agents[2].id, 2);
}

TEST(AgentSelector, SameSeedSameChoiceOtherSeedsDiffer) {
  std::vector<Actor> actors;
  actors.reserve(50);
  for (int i = 0; i < 50; ++i) actors.push_back(Car("v" + std::to_string(100 + i), 7.0 * i, 0));
  auto ego_of = [&](std::int64_t seed) {
    AgentSelector s(Config(2, "random", "on_leave"), seed, "s.yaml");
    return s.Update(actors)[0].actor_id;
  };
  EXPECT_EQ(ego_of(5), ego_of(5));
  bool differs = false;
  for (int seed = 6; seed < 12; ++seed) differs = differs || ego_of(seed) != ego_of(5);
  EXPECT_TRUE(differs);
}

TEST(AgentSelector, TooFewEligibleVehiclesIsAnError) {
  const std::vector<Actor> actors{Car("a", 0, 0), Car("b", 5, 0, ActorClass::kBus)};
  AgentSelector selector(Config(2, "cluster", "on_leave"), 1, "s.yaml");
  try {
    selector.Update(actors);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("s.yaml: 'agents.connected_vehicles': 2 connected "
                                         "vehicles requested but only 1 of the 2 vehicles"),
              std::string::npos)
        << e.what();
  }
}

TEST(AgentSelector, RefillsALeavingVehicleWithTheEgosNearest) {
  std::vector<Actor> actors{Car("a", 0, 0), Car("b", 10, 0), Car("c", 30, 0), Car("d", 200, 0)};
  AgentSelector selector(Config(2, "cluster", "on_leave"), 1, "s.yaml");
  std::vector<Agent> agents = selector.Update(actors);
  const std::string ego = agents[0].actor_id;
  const std::string other = agents[1].actor_id;
  // Remove the non-ego agent's vehicle: the nearest remaining car to the ego takes its slot.
  std::vector<Actor> next;
  for (const Actor& a : actors) {
    if (a.id != other) next.push_back(a);
  }
  agents = selector.Update(next);
  ASSERT_EQ(agents.size(), 2u);
  EXPECT_EQ(agents[0].actor_id, ego);
  EXPECT_NE(agents[1].actor_id, other);
  EXPECT_EQ(selector.replacements(), 1);
}

TEST(AgentSelector, OutOfRangeReplacesDriftingVehicles) {
  std::vector<Actor> actors{Car("a", 0, 0), Car("b", 10, 0), Car("c", 20, 0)};
  AgentsConfig config = Config(2, "cluster", "out_of_range");
  AgentSelector selector(config, 3, "s.yaml");
  std::vector<Agent> agents = selector.Update(actors);
  const std::string ego = agents[0].actor_id;
  const std::string other = agents[1].actor_id;
  // Move the non-ego agent 500 m away.
  for (Actor& a : actors) {
    if (a.id == other) a.center.x() += 500;
  }
  agents = selector.Update(actors);
  EXPECT_EQ(agents[0].actor_id, ego);
  EXPECT_NE(agents[1].actor_id, other);
}

TEST(MountedLidarPose, RoofMountOnARotatedCar) {
  Actor car = Car("a", 10, 20);
  car.yaw = M_PI / 2;  // facing north
  MountConfig mount;
  mount.x = 1.0;  // 1 m forward of the box centre
  mount.z = 1.9;
  const PlanarPose pose = MountedLidarPose(car, mount);
  EXPECT_NEAR(pose.position.x(), 10.0, 1e-12);
  EXPECT_NEAR(pose.position.y(), 21.0, 1e-12);
  EXPECT_NEAR(pose.position.z(), 1.9, 1e-12);  // ground = 0.75 - 1.5 / 2
  EXPECT_DOUBLE_EQ(pose.yaw, M_PI / 2);
}

}  // namespace
}  // namespace codiff::sim
