// Each attacker sends what it says: ghosts on road the ego sees free (boxes and a point cluster),
// non-finite boxes and points, and replays of the sender's old data.
#include "pipeline/cooperative/attacks.h"

#include <gtest/gtest.h>

#include <cmath>

#include "synthetic_sweep.h"

namespace codiff::pipeline {
namespace {

using testing::Agent;
using testing::Car;
using testing::Pose;

// A straight road along x through the ego (agent 0 at the origin), two cars on it, and an
// attacker (agent 1) 20 m ahead facing the ego.
struct Scene {
  std::vector<sim::Actor> actors{Car(7, 20, 2, 0), Car(8, -15, -2, M_PI)};
  CooperativeFrame frame;
  Scene() {
    frame.tick = 12;
    frame.actors = actors;
    frame.agents = {Agent(0, Pose(0, 0, 1.9, 0), actors),
                    Agent(1, Pose(30, -2, 1.9, M_PI), actors)};
  }
};

sim::Channel Attacking(const std::string& kind, const std::string& field = "pose") {
  return testing::AttackerChannel(kind, field);
}

Message Receive1(const Scene& s, const sim::Channel& channel) {
  return testing::ReceiveFrom(s.frame, channel);
}

bool Inside(const Box3d& box, const Eigen::Vector3d& p, double tolerance) {
  const Eigen::Vector3d d = p - box.center;
  const double c = std::cos(box.yaw), s = std::sin(box.yaw);
  return std::abs(c * d.x() + s * d.y()) <= box.size.x() / 2 + tolerance &&
         std::abs(-s * d.x() + c * d.y()) <= box.size.y() / 2 + tolerance &&
         std::abs(d.z()) <= box.size.z() / 2 + tolerance;
}

TEST(Attacks, GhostsStandOnFreeRoadAwayFromEveryVehicle) {
  const Scene s;
  Rng rng(5);
  const std::vector<Box3d> ghosts = PlaceGhosts(s.frame.agents[0], s.actors, 5, &rng);
  ASSERT_EQ(ghosts.size(), 5u);
  for (std::size_t i = 0; i < ghosts.size(); ++i) {
    const Box3d& g = ghosts[i];
    const double range = g.center.head<2>().norm();
    EXPECT_GE(range, 8.0);
    EXPECT_LE(range, 45.0);
    EXPECT_NEAR(g.center.z(), g.size.z() / 2, 1e-3);  // standing on the road (z = 0)
    EXPECT_GT(g.size.x(), 4.0);
    for (const sim::Actor& a : s.actors) {
      EXPECT_EQ(BevIntersectionArea(g, {a.center, a.size, a.yaw}), 0.0);
      EXPECT_GT((g.center - a.center).head<2>().norm(), 3.0);
    }
    for (std::size_t j = 0; j < i; ++j) EXPECT_EQ(BevIntersectionArea(g, ghosts[j]), 0.0);
    // The ego's sweep hit road right there (the ghost is on road it sees).
    bool on_seen_road = false;
    const lidar::PointCloud& c = s.frame.agents[0].cloud;
    for (std::size_t k = 0; k < c.size() && !on_seen_road; ++k) {
      on_seen_road = c.label[k] == static_cast<int>(lidar::SurfaceClass::kRoad) &&
                     std::hypot(c.x[k] - g.center.x(), c.y[k] - g.center.y()) < 0.5;
    }
    EXPECT_TRUE(on_seen_road) << i;
  }
}

TEST(Attacks, GhostMessagesAddBoxesAndPointClustersInTheSendersFrame) {
  const Scene s;
  const sim::Channel channel = Attacking("ghost");
  const Message m = Receive1(s, channel);
  ASSERT_EQ(m.transmission.attack, sim::AttackKind::kGhost);
  const std::vector<Detection> honest(2);
  const lidar::PointCloud& sweep = s.frame.agents[1].cloud;
  const MessageContent c = SentContent(m, honest, sweep, s.frame, s.frame.agents[0], channel);
  ASSERT_EQ(c.boxes.size(), 7u);
  ASSERT_NE(c.cloud, &sweep);
  EXPECT_GT(c.cloud->size(), sweep.size());
  // The same ghosts as placed in W, moved into the attacker's L; every added point on one.
  Rng rng = channel.Stream("ghost", 12, 1, 0);
  const std::vector<Box3d> ghosts = PlaceGhosts(s.frame.agents[0], s.actors, 5, &rng);
  const Eigen::Isometry3d X_W_L = s.frame.agents[1].lidar.ToIsometry();
  for (int i = 0; i < 5; ++i) {
    const Detection& d = c.boxes[2 + i];
    EXPECT_LT((X_W_L * d.box.center - ghosts[i].center).norm(), 1e-9);
    EXPECT_GE(d.score, 0.6);
  }
  int per_ghost[5] = {};
  for (std::size_t k = sweep.size(); k < c.cloud->size(); ++k) {
    const Eigen::Vector3d p(c.cloud->x[k], c.cloud->y[k], c.cloud->z[k]);
    int on = -1;
    for (int i = 0; i < 5; ++i) on = Inside(c.boxes[2 + i].box, p, 1e-3) ? i : on;
    ASSERT_GE(on, 0) << "point " << k << " on no ghost";
    ++per_ghost[on];
  }
  for (int i = 0; i < 5; ++i) EXPECT_GT(per_ghost[i], 50) << i;
  EXPECT_EQ(SentContent(m, honest, sweep, s.frame, s.frame.agents[0], channel).boxes[4].box.center,
            c.boxes[4].box.center);  // deterministic
}

TEST(Attacks, NonFiniteContentAndHonestMessagesUntouched) {
  const Scene s;
  const std::vector<Detection> honest(3);
  const lidar::PointCloud& sweep = s.frame.agents[1].cloud;
  const sim::Channel boxes = Attacking("nonfinite", "boxes");
  const MessageContent b =
      SentContent(Receive1(s, boxes), honest, sweep, s.frame, s.frame.agents[0], boxes);
  ASSERT_EQ(b.boxes.size(), 3u);
  for (const Detection& d : b.boxes) EXPECT_TRUE(std::isnan(d.box.center.x()));
  EXPECT_EQ(b.cloud, &sweep);
  const sim::Channel points = Attacking("nonfinite", "points");
  const MessageContent p =
      SentContent(Receive1(s, points), honest, sweep, s.frame, s.frame.agents[0], points);
  ASSERT_EQ(p.cloud->size(), sweep.size());
  EXPECT_TRUE(std::isnan(p.cloud->x[0]));
  EXPECT_TRUE(std::isnan(p.cloud->z[10]));
  EXPECT_FALSE(std::isnan(p.cloud->x[1]));
  const sim::Channel none{sim::ChannelConfig{}};
  const MessageContent h =
      SentContent(Receive1(s, none), honest, sweep, s.frame, s.frame.agents[0], none);
  EXPECT_EQ(h.cloud, &sweep);
  EXPECT_EQ(h.boxes.size(), 3u);
}

TEST(Attacks, ReplayedMessagesCarryTheOldDataAndPose) {
  sim::ChannelConfig c;
  sim::AttackerConfig a;
  a.agents = {1};
  a.kind = sim::AttackKind::kReplay;
  a.age_ms = 300;
  c.attackers = {a};
  c.sigma_t = 0.2;
  const sim::Channel channel(c);
  FrameHistory history(channel.MaxAgeFrames() + 1);
  for (int t = 0; t < 8; ++t) {
    CooperativeFrame frame;
    frame.tick = t;
    frame.agents = {AgentFrame{}, AgentFrame{}};
    frame.agents[1].id = 1;
    frame.agents[1].lidar = Pose(10.0 * t, 0, 1.9, 0);
    frame.agents[1].cloud.Add(static_cast<float>(t), 0, 0, 0, 0, 0, -1);
    history.Push(frame);
  }
  const Message m = Receive(history, 0, channel)[1];
  ASSERT_EQ(m.transmission.attack, sim::AttackKind::kReplay);
  EXPECT_EQ(m.transmission.delay_frames, 3);
  ASSERT_NE(m.data, nullptr);
  EXPECT_EQ(m.data->cloud.x[0], 4.0f);  // the sweep of tick 7 - 3
  EXPECT_EQ(m.transmission.true_pose.position.x(), 40.0);
  EXPECT_EQ(m.transmission.stamp, 7);  // stamped as current
}

}  // namespace
}  // namespace codiff::pipeline
