#include "pipeline/ground_truth.h"

#include <gtest/gtest.h>

#include <cmath>

#include "pipeline/messages.h"

namespace codiff::pipeline {
namespace {

sim::Actor Box(int uid, double x, double y, double yaw = 0.0) {
  sim::Actor a;
  a.uid = uid;
  a.size = {4.0, 2.0, 1.5};
  a.center = {x, y, 0.75};
  a.yaw = yaw;
  return a;
}

AgentFrame Agent(int id, int uid, double x, double y, double yaw, const std::vector<int>& labels) {
  AgentFrame a;
  a.id = id;
  a.actor_uid = uid;
  a.lidar.position = {x, y, 1.9};
  a.lidar.yaw = yaw;
  for (const int l : labels) a.cloud.Add(0, 0, 0, 0, 0, 0, l);
  return a;
}

TEST(GroundTruth, RangeVisibilityAndTheEgoFrame) {
  CooperativeFrame frame;
  // Ego (uid 0) at (100, 50) facing north; others in the world frame.
  frame.actors = {Box(0, 100, 50, M_PI / 2), Box(1, 100, 80), Box(2, 70, 50),
                  Box(3, 100, 200),          Box(4, 100, 90), Box(5, 139.5, 50)};
  frame.agents = {Agent(0, 0, 100, 50, M_PI / 2, {1, 1, 1}),
                  Agent(1, 4, 100, 95, 0.0, {2, 4, 4})};  // sees 2 (and itself, 4)
  sim::EvaluationConfig config;  // x in [-140.8, 140.8], y in [-40, 40]; min_points 1
  config.min_points = 2;
  const std::vector<GroundTruthBox> gt = GroundTruth(frame, 0, config);
  // 0 is the ego itself; 3 is 150 m ahead, beyond x = 140.8; 5 is 39.5 m to the right, so its
  // corners cross y = -40. Box 2 is 30 m to the left: inside.
  std::vector<int> uids;
  for (const auto& b : gt) uids.push_back(b.uid);
  EXPECT_EQ(uids, (std::vector<int>{1, 2, 4}));
  const GroundTruthBox& one = gt[0];
  // 30 m north of an ego facing north: straight ahead, turned by -90 degrees.
  EXPECT_NEAR(one.center.x(), 30.0, 1e-9);
  EXPECT_NEAR(one.center.y(), 0.0, 1e-9);
  EXPECT_NEAR(one.center.z(), 0.75 - 1.9, 1e-9);
  EXPECT_NEAR(one.yaw, -M_PI / 2, 1e-12);
  EXPECT_NEAR(one.distance, 30.0, 1e-9);
  EXPECT_EQ(one.points_per_agent, (std::vector<int>{3, 0}));
  EXPECT_TRUE(one.visible);
  EXPECT_FALSE(gt[1].visible);  // one point from agent 1 < min_points 2
  EXPECT_TRUE(gt[2].visible);   // agent 1's own vehicle, seen by agent 1's... own points: 2
  // With a 30 m communication range agent 1 (45 m away) no longer counts.
  EXPECT_FALSE(GroundTruth(frame, 0, config, 30.0)[2].visible);
}

TEST(Receive, DelayedMessagesCarryTheSendersOlderDataAndBothPoses) {
  sim::ChannelConfig c;
  c.delay = "fixed";
  c.delay_ms = 200;
  c.sigma_t = 0.5;
  const sim::Channel channel(c);
  FrameHistory history(10);
  for (int t = 0; t < 5; ++t) {
    CooperativeFrame frame;
    frame.tick = t;
    frame.agents = {Agent(0, 0, 0, 0, 0, {}), Agent(1, 1, 10.0 * t, 0, 0, {})};
    history.Push(frame);
  }
  const std::vector<Message> messages = Receive(history, 0, channel);
  ASSERT_EQ(messages.size(), 2u);
  EXPECT_EQ(messages[0].sender, 0);
  EXPECT_EQ(messages[0].transmission.delay_frames, 0);  // the ego's own data is never late
  const Message& m = messages[1];
  ASSERT_TRUE(m.transmission.delivered);
  EXPECT_EQ(m.transmission.delay_frames, 2);
  EXPECT_EQ(m.data->lidar.position.x(), 20.0);  // tick 4 - 2
  EXPECT_EQ(m.transmission.true_pose.position.x(), 20.0);
  EXPECT_NE(m.transmission.noisy_pose.position.x(), 20.0);
  EXPECT_THROW(CheckDelayFits(channel, 2, "d"), Error);
  EXPECT_NO_THROW(CheckDelayFits(channel, 3, "d"));
}

}  // namespace
}  // namespace codiff::pipeline
