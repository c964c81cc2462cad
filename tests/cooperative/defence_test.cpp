// The ego's defence on a small synthetic road: its free-space map, the checks where messages
// enter, and the screening against its own sweep. Honest senders pass; every attacker is caught.
#include "pipeline/cooperative/defence.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "sim/sumo_convert.h"
#include "synthetic_sweep.h"

namespace codiff::pipeline {
namespace {

using testing::Agent;
using testing::Car;
using testing::Pose;

// A road through the ego (agent 0 at the origin, facing +x) with six cars; agent 1, 30 m ahead
// and facing the ego, is the sender. Its message carries the cars it sees, in its L.
struct Scene {
  std::vector<sim::Actor> actors{Car(10, 12, 3, 0),        Car(11, 22, -3, 0),
                                 Car(12, -12, -3, M_PI),   Car(13, 40, 3, 0.1),
                                 Car(14, 18, 9, M_PI / 2), Car(15, -25, 3, 0)};
  CooperativeFrame frame;
  Scene() {
    frame.tick = 20;
    frame.actors = actors;
    frame.agents = {Agent(0, Pose(0, 0, 1.9, 0), actors), Agent(1, Pose(30, 0, 1.9, M_PI), actors)};
  }
  const AgentFrame& ego() const { return frame.agents[0]; }
  const AgentFrame& sender() const { return frame.agents[1]; }
  FreeSpaceMap Map() const { return FreeSpaceMap(ego().cloud, 1.9); }

  // The sender's detections: every car with 10 or more of its points, exactly.
  std::vector<Detection> SenderBoxes() const {
    std::vector<Detection> boxes;
    const Eigen::Isometry3d X_L_W = sender().lidar.ToIsometry().inverse();
    for (const sim::Actor& a : actors) {
      int points = 0;
      for (const int label : sender().cloud.label) points += label == a.uid ? 1 : 0;
      if (points < 10) continue;
      Detection d;
      d.box = {X_L_W * a.center, a.size, sim::WrapAngle(a.yaw - sender().lidar.yaw)};
      d.score = 0.8;
      d.variance = {0.04, 0.04, 0.001};
      boxes.push_back(d);
    }
    return boxes;
  }
};

sim::Channel Channel(const std::string& kind = "", const std::string& field = "pose") {
  return testing::AttackerChannel(kind, field);
}

struct Received {
  Message message;
  MessageContent content;
};

// Agent 1's message at the scene's tick through `channel`, with its content.
Received Receive1(const Scene& s, const std::vector<Detection>& boxes,
                  const sim::Channel& channel) {
  Received r;
  r.message = testing::ReceiveFrom(s.frame, channel);
  r.content = SentContent(r.message, boxes, s.sender().cloud, s.frame, s.ego(), channel);
  return r;
}

TEST(FreeSpace, RoadBetweenEgoAndCarsIsFreeCarsAreOccupiedShadowsUnknown) {
  const Scene s;
  const FreeSpaceMap map = s.Map();
  EXPECT_EQ(map.At(6, 0), FreeSpaceMap::Cell::kFree);        // open road ahead
  EXPECT_EQ(map.At(9.8, 3), FreeSpaceMap::Cell::kOccupied);  // the first car's rear
  EXPECT_EQ(map.At(16, 4.2), FreeSpaceMap::Cell::kUnknown);  // right behind it
  EXPECT_TRUE(map.Refutes(6, 0, 1));
  EXPECT_FALSE(map.Refutes(9.4, 3, 1));  // next to the car's rear
  const FreeSpaceMap::BoxEvidence on_car = map.Evaluate({{12, 3, 0.75}, {4.5, 1.8, 1.5}, 0});
  EXPECT_EQ(on_car.refuted, 0);
  EXPECT_GT(on_car.occupied, 0);
  const FreeSpaceMap::BoxEvidence on_road = map.Evaluate({{6, -1, 0.75}, {4.5, 1.8, 1.5}, 0});
  EXPECT_GT(on_road.cells, 40);
  EXPECT_EQ(on_road.refuted, on_road.cells);
  // A point at body height on the free road is refuted; one high above the beams is not.
  EXPECT_TRUE(map.RefutesPoint(6, 0, 1.0));
  EXPECT_FALSE(map.RefutesPoint(6, 0, 5.0));
}

// Refutes(x, y, c) is defined cell by cell: free, and no occupied cell within c cells on either
// axis. The map answers from a distance transform; here every cell centre of the scene's map is
// checked against that definition, for every clearance up to 6.
TEST(FreeSpace, RefutesIsFreeWithNoOccupiedCellWithinTheClearance) {
  const Scene s;
  const FreeSpaceMap map = s.Map();
  const FreeSpaceConfig& c = map.config();
  int refuted = 0, spared = 0;
  for (double y = -c.extent + c.cell / 2; y < c.extent; y += c.cell) {
    for (double x = -c.extent + c.cell / 2; x < c.extent; x += c.cell) {
      for (int clearance = 0; clearance <= 6; ++clearance) {
        bool expected = map.At(x, y) == FreeSpaceMap::Cell::kFree;
        for (int dv = -clearance; dv <= clearance && expected; ++dv) {
          for (int du = -clearance; du <= clearance && expected; ++du) {
            expected = map.At(x + du * c.cell, y + dv * c.cell) != FreeSpaceMap::Cell::kOccupied;
          }
        }
        ASSERT_EQ(map.Refutes(x, y, clearance), expected) << x << " " << y << " " << clearance;
        (expected ? refuted : spared) += 1;
      }
    }
  }
  EXPECT_GT(refuted, 1000);
  EXPECT_GT(spared, 1000);
}

TEST(FreeSpace, TheEgosOwnVehicleIsOccupiedNotFree) {
  const Scene s;
  const Box3d self{{0, 0, -1.15}, {4.9, 2.2, 1.5}, 0};
  const FreeSpaceMap map(s.ego().cloud, 1.9, FreeSpaceConfig{}, &self);
  EXPECT_EQ(map.At(2.0, 0), FreeSpaceMap::Cell::kOccupied);
  EXPECT_EQ(s.Map().At(2.0, 0), FreeSpaceMap::Cell::kFree);  // its beams cross its own bonnet
}

TEST(Defence, HonestSendersPassBothStagesWithNoise) {
  const Scene s;
  const FreeSpaceMap map = s.Map();
  const DefenceConfig config;
  const Received r = Receive1(s, s.SenderBoxes(), Channel());
  ASSERT_GE(r.content.boxes.size(), 4u);
  MessageGuard guard(config, 0, 0.0);
  EXPECT_EQ(guard.Admit(r.message, r.content, s.ego().lidar, 20), "");
  // Exact poses, and poses off by 0.2 m / 0.2° (the channel's σ): nothing refused or dropped.
  for (const double err : {0.0, 0.2}) {
    sim::PlanarPose believed = s.sender().lidar;
    believed.position.x() += err;
    believed.position.y() -= err;
    believed.yaw += err * M_PI / 180;
    const Screening screened = Screen(map, s.ego().lidar, believed, r.content, config);
    EXPECT_EQ(screened.reject, "") << err;
    EXPECT_EQ(screened.dropped_boxes, 0) << err;
    EXPECT_GE(screened.tested_boxes, 2) << err;
    EXPECT_GT(screened.tested_points, 300) << err;
    EXPECT_LT(screened.refuted_points, 0.02 * screened.tested_points) << err;
  }
}

// At σ 0.4 m / 0.4° (per agent) a received pose is often off by a metre: judged with the
// stated noise, an honest sender's points and boxes mostly stay within their clearance and the
// message passes, while a sender 5 m / 5° off is still refused.
TEST(Defence, PointsAreJudgedWithinThePoseNoiseTheChannelStates) {
  const Scene s;
  const FreeSpaceMap map = s.Map();
  const DefenceConfig config;
  const PoseNoise noise{0.4, 0.4 * M_PI / 180};
  const Received honest = Receive1(s, s.SenderBoxes(), Channel());
  sim::PlanarPose believed = s.sender().lidar;  // about 1σ of the relative pose on each axis
  believed.position += Eigen::Vector3d(0.7, -0.7, 0);
  believed.yaw += 0.7 * M_PI / 180;
  const Screening strict = Screen(map, s.ego().lidar, believed, honest.content, config);
  const Screening stated = Screen(map, s.ego().lidar, believed, honest.content, config, noise);
  EXPECT_GT(stated.tested_points, 300);
  EXPECT_EQ(stated.tested_points, strict.tested_points);
  EXPECT_LT(stated.refuted_points, strict.refuted_points) << strict.refuted_points;
  EXPECT_LT(stated.refuted_points, 0.05 * stated.tested_points);
  EXPECT_EQ(stated.reject, "");

  const Received attacked = Receive1(s, s.SenderBoxes(), Channel("pose_offset"));
  const Screening offset = Screen(map, s.ego().lidar, attacked.message.transmission.noisy_pose,
                                  attacked.content, config, noise);
  EXPECT_NE(offset.reject, "");
}

TEST(Defence, GhostSendersAreRefusedOrTheirGhostsDropped) {
  const Scene s;
  const FreeSpaceMap map = s.Map();
  const Received r = Receive1(s, s.SenderBoxes(), Channel("ghost"));
  const std::size_t honest = s.SenderBoxes().size();
  ASSERT_EQ(r.content.boxes.size(), honest + 5);
  DefenceConfig config;
  MessageGuard guard(config, 0, 0.0);
  EXPECT_EQ(guard.Admit(r.message, r.content, s.ego().lidar, 20), "");  // well-formed
  const Screening both = Screen(map, s.ego().lidar, s.sender().lidar, r.content, config);
  EXPECT_EQ(both.reject, "boxes in free space");
  EXPECT_GE(both.dropped_boxes, 4);
  EXPECT_GE(both.refuted_points, 300);
  config.policy = "drop";  // only the ghosts go: the honest boxes stay
  const Screening drop = Screen(map, s.ego().lidar, s.sender().lidar, r.content, config);
  EXPECT_EQ(drop.reject, "");
  EXPECT_GE(drop.boxes.size(), honest);
  EXPECT_LE(drop.boxes.size(), honest + 1);
  EXPECT_LT(drop.cloud->size(), r.content.cloud->size());
  config.policy = "reject";  // refused, nothing dropped
  const Screening reject = Screen(map, s.ego().lidar, s.sender().lidar, r.content, config);
  EXPECT_EQ(reject.reject, "boxes in free space");
  EXPECT_EQ(reject.boxes.size(), honest + 5);
}

TEST(Defence, PoseOffsetSendersAreRefusedWithoutCalibration) {
  const Scene s;
  const FreeSpaceMap map = s.Map();
  const Received r = Receive1(s, s.SenderBoxes(), Channel("pose_offset"));
  ASSERT_EQ(r.message.transmission.attack, sim::AttackKind::kPoseOffset);
  MessageGuard guard(DefenceConfig{}, 0, 0.0);
  EXPECT_EQ(guard.Admit(r.message, r.content, s.ego().lidar, 20), "");  // 5 m is in range
  // Aligner "none": the boxes are placed with the pose as received.
  const Screening screened =
      Screen(map, s.ego().lidar, r.message.transmission.noisy_pose, r.content, DefenceConfig{});
  EXPECT_NE(screened.reject, "");
  EXPECT_GT(screened.refuted_points, 0.1 * screened.tested_points);
}

TEST(Defence, AVehicleSenderSaidToStandOnFreeRoadIsRefuted) {
  const Scene s;
  const FreeSpaceMap map = s.Map();
  // Where a vehicle sender would be seen (the car at (22, -3)), and on the open road ahead.
  EXPECT_FALSE(SenderPositionRefuted(map, s.ego().lidar, Pose(22.2, -3.1, 1.9, 0.01), {}));
  EXPECT_TRUE(SenderPositionRefuted(map, s.ego().lidar, Pose(7, 0, 1.9, 0), {}));
  // Behind a car (a shadow) nothing is known: not refuted.
  EXPECT_FALSE(SenderPositionRefuted(map, s.ego().lidar, Pose(17.5, 4.5, 1.9, 0), {}));
}

TEST(Defence, AFailedCalibrationOfAnHonestSenderFallsBackToItsReceivedPose) {
  const Scene s;
  const FreeSpaceMap map = s.Map();
  const Received r = Receive1(s, s.SenderBoxes(), Channel());
  calib::AgentCalibration c;
  c.corrected = s.sender().lidar;
  c.corrected.position.y() += 3.0;  // the aligner moved it 3 m sideways
  // (the scene's sender carries no vehicle of its own: judged as an RSU would be)
  const Verdict v = Judge(map, s.ego().lidar, s.sender().lidar, c, false, r.content, {});
  EXPECT_EQ(v.reason, "");
  EXPECT_TRUE(v.calibration_refuted);
  EXPECT_EQ(v.pose.position, s.sender().lidar.position);
  // Without the fallback (the calibrated pose is all there is) the same message is refused.
  const Verdict alone = Judge(map, s.ego().lidar, c.corrected, c, false, r.content, {});
  EXPECT_NE(alone.reason, "");
  c.fallback = calib::Fallback::kImplausibleCorrection;
  EXPECT_EQ(Judge(map, s.ego().lidar, s.sender().lidar, c, false, r.content, {}).reason,
            "implausible correction");
}

TEST(Defence, ReplaysStaleAndFutureStampsAreRefusedWhereTheyEnter) {
  const Scene s;
  const Received r = Receive1(s, s.SenderBoxes(), Channel());
  MessageGuard guard(DefenceConfig{}, 2, 0.0);  // the channel delays by up to 2 frames
  EXPECT_EQ(guard.Admit(r.message, r.content, s.ego().lidar, 20), "");
  Message again = r.message;  // the same message resent with its old stamp
  EXPECT_EQ(guard.Admit(again, r.content, s.ego().lidar, 21), "replayed stamp");
  EXPECT_EQ(guard.Admit(again, r.content, s.ego().lidar, 23), "stale stamp");
  again.transmission.stamp = 25;  // stamped as current
  EXPECT_EQ(guard.Admit(again, r.content, s.ego().lidar, 25), "replayed content");
  again.transmission.stamp = 30;
  EXPECT_EQ(guard.Admit(again, r.content, s.ego().lidar, 29), "stamp in the future");
  // A new message of the same sender still enters.
  Received next = Receive1(s, s.SenderBoxes(), Channel());
  next.content.boxes.pop_back();
  next.message.transmission.stamp = 26;
  EXPECT_EQ(guard.Admit(next.message, next.content, s.ego().lidar, 26), "");
  // On a slow link the ego holds the newest message that has arrived for frames: no replay.
  Message held = next.message;
  held.transmission.held = true;
  EXPECT_EQ(guard.Admit(held, next.content, s.ego().lidar, 27), "");
  EXPECT_EQ(guard.Admit(held, next.content, s.ego().lidar, 29), "stale stamp");  // still aged
}

TEST(Defence, NonFiniteAbsurdAndFarMessagesNeverGetIn) {
  const Scene s;
  const std::vector<Detection> boxes = s.SenderBoxes();
  const auto reason = [&](const sim::Channel& channel) {
    MessageGuard guard(DefenceConfig{}, 0, 0.0);
    const Received r = Receive1(s, boxes, channel);
    return guard.Admit(r.message, r.content, s.ego().lidar, 20);
  };
  EXPECT_EQ(reason(Channel("nonfinite", "pose")), "non-finite pose");
  EXPECT_EQ(reason(Channel("nonfinite", "boxes")), "non-finite box");
  EXPECT_EQ(reason(Channel("nonfinite", "points")), "non-finite points");
  sim::ChannelConfig far;
  sim::AttackerConfig a;
  a.agents = {1};
  a.kind = sim::AttackKind::kPoseOffset;
  a.offset_m = 2000;
  far.attackers = {a};
  EXPECT_EQ(reason(sim::Channel(far)), "pose out of range");
  std::vector<Detection> huge = boxes;
  huge[0].box.size.x() = 80;
  MessageGuard guard(DefenceConfig{}, 0, 0.0);
  Received r = Receive1(s, huge, Channel());
  EXPECT_EQ(guard.Admit(r.message, r.content, s.ego().lidar, 20), "implausible box");
}

TEST(Defence, NonFiniteInputsNeverBreakTheMapOrTheScreening) {
  Scene s;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  lidar::PointCloud sweep = s.ego().cloud;
  sweep.Add(nan, 1, 1, 0, 0, 0, -1);
  sweep.Add(std::numeric_limits<float>::infinity(), 1, 1, 0, 0, 0, -1);
  const FreeSpaceMap map(sweep, 1.9);
  EXPECT_EQ(map.At(6, 0), FreeSpaceMap::Cell::kFree);
  EXPECT_EQ(map.At(nan, 0), FreeSpaceMap::Cell::kUnknown);
  const Box3d bad{{nan, 0, 0}, {std::numeric_limits<double>::infinity(), 2, 2}, 0};
  EXPECT_EQ(map.Evaluate(bad).cells, 0);
  const sim::Channel channel = Channel("nonfinite", "points");
  const Received r = Receive1(s, s.SenderBoxes(), channel);
  sim::PlanarPose nan_pose = s.sender().lidar;
  nan_pose.yaw = nan;
  const Screening screened = Screen(map, s.ego().lidar, nan_pose, r.content, DefenceConfig{});
  EXPECT_EQ(screened.tested_points, 0);
}

TEST(Defence, ConfigErrorsNameTheField) {
  DefenceConfig c;
  c.policy = "maybe";
  try {
    c.Validate("flags");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "flags: 'defence.policy': expected off | reject | drop | both");
  }
}

}  // namespace
}  // namespace codiff::pipeline
