// Late and early fusion place other agents' boxes and points in the ego frame exactly.
#include "pipeline/cooperative/fusion.h"

#include <gtest/gtest.h>

#include <cmath>

#include "tests/cooperative/synthetic_sweep.h"

namespace codiff::pipeline {
namespace {

sim::PlanarPose Pose(double x, double y, double z, double yaw) {
  sim::PlanarPose p;
  p.position = {x, y, z};
  p.yaw = yaw;
  return p;
}

Detection Box(double x, double y, double yaw, double score) {
  Detection d;
  d.box.center = {x, y, -1.0};
  d.box.size = {4.0, 1.8, 1.5};
  d.box.yaw = yaw;
  d.score = score;
  d.variance = {0.04, 0.01, 0.001};
  return d;
}

TEST(Fusion, TransformsBoxesAndVariancesIntoTheEgoFrame) {
  // The other agent sits 10 m ahead of the ego, turned by 90 degrees: its x axis is the ego's y.
  const sim::PlanarPose ego = Pose(100, 50, 1.9, 0.3);
  const Eigen::Isometry3d X_W_E = ego.ToIsometry();
  const Eigen::Vector3d other_in_ego(10, 0, 0);
  const Eigen::Vector3d other_w = X_W_E * other_in_ego;
  const sim::PlanarPose other = Pose(other_w.x(), other_w.y(), 1.9, 0.3 + M_PI / 2);
  const std::vector<Detection> theirs{Box(5, 0, 0.0, 0.9)};
  const std::vector<Detection> fused = LateFusion(ego, {}, {{other, &theirs}}, PostprocessConfig{});
  ASSERT_EQ(fused.size(), 1u);
  EXPECT_NEAR(fused[0].box.center.x(), 10.0, 1e-9);
  EXPECT_NEAR(fused[0].box.center.y(), 5.0, 1e-9);
  EXPECT_NEAR(fused[0].box.center.z(), -1.0, 1e-9);
  EXPECT_NEAR(fused[0].box.yaw, M_PI / 2, 1e-9);
  EXPECT_NEAR(fused[0].variance.x(), 0.01, 1e-12);  // x and y variances swap under 90 degrees
  EXPECT_NEAR(fused[0].variance.y(), 0.04, 1e-12);
}

// A car at 10 m/s seen by a sender driving at 5 m/s: its displacement between the sender's two
// messages, with the sender's own motion taken out, is its velocity; the box moves by it over
// the message's age to where the car is now. Standing, unpaired and non-mutual boxes stay.
TEST(Fusion, MotionCompensationMovesBoxesByTheirVelocityOverTheAge) {
  const double step = 0.1, age = 0.2;
  // World: the car at x = 100 then, 101 at capture; the sender at 0 then, 0.5 at capture.
  Eigen::Isometry3d X_now_then = Eigen::Isometry3d::Identity();
  X_now_then.translation() = Eigen::Vector3d(-0.5, 0, 0);
  const std::vector<Detection> previous{Box(100.0, 3.0, 0, 0.9), Box(40.0, -8.0, 0, 0.8),
                                        Box(60.0, 20.0, 0, 0.7)};
  // In L at capture: the car at 100.5; a parked car at 39.5 (jitter 0.04 m) ...
  const std::vector<Detection> now{Box(100.5, 3.0, 0, 0.9), Box(39.54, -8.0, 0, 0.8),
                                   // ... a new box with no earlier one within the gate ...
                                   Box(-30.0, 5.0, 0, 0.6),
                                   // ... and a second box near the car, which is not its
                                   // previous box's nearest.
                                   Box(101.6, 3.0, 0, 0.5)};
  const std::vector<Detection> moved = ExtrapolateBoxes(now, previous, X_now_then, step, age);
  ASSERT_EQ(moved.size(), now.size());
  EXPECT_NEAR(moved[0].box.center.x(), 100.5 + 10.0 * age, 1e-9);  // = 103 in the world - 0.5
  EXPECT_NEAR(moved[0].box.center.y(), 3.0, 1e-9);
  EXPECT_EQ(moved[0].score, now[0].score);
  EXPECT_EQ(moved[1].box.center, now[1].box.center);  // 0.4 m/s: standing
  EXPECT_EQ(moved[2].box.center, now[2].box.center);  // unpaired
  EXPECT_EQ(moved[3].box.center, now[3].box.center);  // not mutual
  // No age, no previous message: nothing moves.
  EXPECT_EQ(ExtrapolateBoxes(now, previous, X_now_then, step, 0.0)[0].box.center,
            now[0].box.center);
  EXPECT_EQ(ExtrapolateBoxes(now, {}, X_now_then, step, age)[0].box.center, now[0].box.center);
  // A pair farther apart than 30 m/s allows is no match.
  const std::vector<Detection> jump{Box(104.0, 3.0, 0, 0.9)};
  EXPECT_EQ(ExtrapolateBoxes(jump, previous, X_now_then, step, age)[0].box.center,
            jump[0].box.center);
}

TEST(Fusion, LateFusionKeepsTheBestOfDuplicates) {
  const sim::PlanarPose ego = Pose(0, 0, 1.9, 0);
  const sim::PlanarPose other = Pose(20, 0, 1.9, M_PI);  // facing the ego
  const std::vector<Detection> mine{Box(10, 0, 0, 0.6), Box(30, 8, 0, 0.5)};
  const std::vector<Detection> theirs{Box(10.2, 0, M_PI, 0.8)};  // the first car, seen by both
  const std::vector<Detection> fused =
      LateFusion(ego, mine, {{other, &theirs}}, PostprocessConfig{});
  ASSERT_EQ(fused.size(), 2u);
  EXPECT_DOUBLE_EQ(fused[0].score, 0.8);
  EXPECT_NEAR(fused[0].box.center.x(), 9.8, 1e-9);
  EXPECT_DOUBLE_EQ(fused[1].score, 0.5);
}

// A grid method's boxes stay as they are; late fusion's add only what lies outside the grid and
// overlaps none of them: the car at 60 m is kept, the one inside the grid is not (the grid
// method's own answer there stands), and a late box straddling the border on a kept box is a
// duplicate of it.
TEST(Fusion, LateBeyondTheGridAddsOnlyTheBoxesOutsideIt) {
  const BevRange grid{-48, -48, 48, 48};
  const std::vector<Detection> inside{Box(47.5, 0, 0, 0.4), Box(10, 5, 0, 0.3)};
  const std::vector<Detection> late{Box(60, 2, 0, 0.9), Box(20, -5, 0, 0.9), Box(48.3, 0, 0, 0.9),
                                    Box(-70, 40, 0.5, 0.2)};
  const std::vector<Detection> out = WithLateBeyondGrid(inside, late, grid, 0.15);
  ASSERT_EQ(out.size(), 4u);
  EXPECT_DOUBLE_EQ(out[0].box.center.x(), 47.5);  // the grid method's, first and unchanged
  EXPECT_DOUBLE_EQ(out[1].box.center.x(), 10.0);
  EXPECT_DOUBLE_EQ(out[2].box.center.x(), 60.0);
  EXPECT_DOUBLE_EQ(out[3].box.center.x(), -70.0);
  // Nothing from late when there is nothing beyond the grid.
  EXPECT_EQ(WithLateBeyondGrid(inside, {Box(20, -5, 0, 0.9)}, grid, 0.15).size(), 2u);
}

TEST(Fusion, TheEgosOwnVehicleIsNeverADetection) {
  // The ego's body: 4.8 x 2.2 m, centre 1 m behind the sensor, turned by 30 degrees.
  Box3d own;
  own.center = {-1.0, 0.0, -1.1};
  own.size = {4.8, 2.2, 1.6};
  own.yaw = M_PI / 6;
  const Eigen::Vector2d along(std::cos(own.yaw), std::sin(own.yaw));
  const Eigen::Vector2d across(-along.y(), along.x());
  const auto at = [&](double l, double w) {
    const Eigen::Vector2d p = own.center.head<2>() + l * along + w * across;
    return Box(p.x(), p.y(), own.yaw, 0.9);
  };
  // Inside along its length but outside its width once unrotated, and the reverse: kept.
  const std::vector<Detection> kept =
      DropOwnVehicle({at(0, 0), at(2.3, 1.0), at(2.5, 0), at(0, 1.2), Box(20, 3, 0, 0.8)}, own);
  ASSERT_EQ(kept.size(), 3u);
  EXPECT_NEAR(kept[0].box.center.x(), at(2.5, 0).box.center.x(), 1e-12);
  EXPECT_NEAR(kept[1].box.center.y(), at(0, 1.2).box.center.y(), 1e-12);
  EXPECT_EQ(kept[2].box.center.x(), 20.0);
}

TEST(Fusion, EarlyFusionPutsEveryPointInTheEgoGroundFrame) {
  lidar::PointCloud ego_cloud, other_cloud;
  ego_cloud.Add(1, 2, -1.9f, 0.5f, 0, 0, -1);
  other_cloud.Add(1, 0, -5.5f, 0.25f, 0, 0, -1);  // the road under an RSU mast, 1 m ahead
  const sim::PlanarPose ego = Pose(0, 0, 1.9, 0);
  const sim::PlanarPose rsu = Pose(0, 10, 5.5, -M_PI / 2);  // 10 m left, looking right
  const DetectorSample s = EarlyFusionSample(ego, ego_cloud, 1.9, {{rsu, &other_cloud}});
  ASSERT_EQ(s.x.size(), 2u);
  EXPECT_NEAR(s.z[0], 0.0, 1e-6);
  EXPECT_NEAR(s.x[1], 0.0, 1e-5);
  EXPECT_NEAR(s.y[1], 9.0, 1e-5);
  EXPECT_NEAR(s.z[1], 0.0, 1e-5);  // on the road in G, whatever the mast height
  EXPECT_FLOAT_EQ(s.intensity[1], 0.25f);
}

TEST(Fusion, FusedTrainingSampleMergesTheSweepsInRangeAndCountsTheirPoints) {
  // A car between an ego and a second vehicle 30 m apart; a third vehicle 200 m away.
  const std::vector<sim::Actor> actors{testing::Car(7, 15, 4, 0.3)};
  CooperativeFrame frame;
  frame.actors = actors;
  frame.agents.push_back(testing::Agent(0, testing::Pose(0, 0, 1.9, 0), actors));
  frame.agents.push_back(testing::Agent(1, testing::Pose(30, 0, 1.9, M_PI), actors));
  frame.agents.push_back(testing::Agent(2, testing::Pose(200, 0, 1.9, 0), actors));
  const DetectorConfig config;
  const DetectorSample fused = FusedTrainingSample(frame, 0, config, 70.0);
  const DetectorSample alone = MakeTrainingSample(frame, 0, config);
  // The union of the two sweeps in range, not the third.
  EXPECT_EQ(fused.x.size(), frame.agents[0].cloud.size() + frame.agents[1].cloud.size());
  ASSERT_EQ(fused.boxes.size(), 1u);
  ASSERT_EQ(alone.boxes.size(), 1u);
  int on_car[2] = {0, 0};
  for (int a = 0; a < 2; ++a) {
    for (const int label : frame.agents[a].cloud.label) on_car[a] += label == 7;
  }
  ASSERT_GT(on_car[1], 0);
  EXPECT_EQ(alone.boxes[0].points, on_car[0]);
  EXPECT_EQ(fused.boxes[0].points, on_car[0] + on_car[1]);
  EXPECT_EQ(fused.boxes[0].cls, sim::ActorClass::kCar);
  // The box is the same in both: the ego's ground frame.
  EXPECT_NEAR((fused.boxes[0].box.center - alone.boxes[0].box.center).norm(), 0.0, 1e-12);
  // Range 0: every agent.
  EXPECT_EQ(FusedTrainingSample(frame, 0, config, 0.0).x.size(),
            fused.x.size() + frame.agents[2].cloud.size());
}

TEST(Fusion, ADelayedSendersTrainingSweepAndPoseAreOfItsCaptureTick) {
  // The sender drove 1.5 m in the 100 ms between its capture and the ego's tick; an RSU sends too.
  const std::vector<sim::Actor> actors{testing::Car(7, 15, 4, 0.3)};
  CooperativeFrame then, now;
  then.tick = 9, then.time = 0.9, now.tick = 10, now.time = 1.0;
  then.actors = now.actors = actors;
  for (CooperativeFrame* f : {&then, &now}) {
    f->agents.push_back(testing::Agent(0, testing::Pose(0, 0, 1.9, 0), actors));
  }
  then.agents.push_back(testing::Agent(1, testing::Pose(28.5, 2, 1.9, M_PI), actors));
  now.agents.push_back(testing::Agent(1, testing::Pose(30, 2, 1.9, M_PI), actors));
  now.agents.push_back(testing::Agent(-1, testing::Pose(10, -12, 5.0, 0.5), actors));
  now.agents.back().kind = sim::AgentKind::kRsu;
  CooperativeSampling sampling;
  sampling.sigma_min = sampling.sigma_max = 0.0;
  sampling.max_delay_frames = 1;
  sampling.feature_frame =
      FeatureFrame::kSender;  // the sweeps in their own frames, with the poses to warp by
  const DetectorConfig config;
  // Over seeds the delay k is 0 or 1; with k = 1 the vehicle's sweep and pose are of tick 9 (the
  // RSU, absent from tick 9, sends its sweep of now); with k = 0 both are of now.
  int delayed = 0, fresh = 0;
  for (std::uint64_t seed = 0; seed < 16; ++seed) {
    const DetectorSample s = CooperativeTrainingSample(now, 0, config, sampling, seed, {&then});
    ASSERT_EQ(s.senders.size(), 2u);
    EXPECT_FALSE(s.infrastructure);
    for (const DetectorSample::Sender& sender : s.senders) {
      if (sender.infrastructure) {
        EXPECT_EQ(sender.delay_s, 0.0);
        EXPECT_NEAR(sender.x_m, 10.0, 1e-9);
        continue;
      }
      const bool old = sender.delay_s > 0;
      (old ? delayed : fresh) += 1;
      if (old) {
        EXPECT_NEAR(sender.delay_s, 0.1, 1e-12);
      }
      EXPECT_NEAR(sender.x_m, old ? 28.5 : 30.0, 1e-9);
      EXPECT_NEAR(sender.y_m, 2.0, 1e-9);
      EXPECT_EQ(sender.x.size(), (old ? then : now).agents[1].cloud.size());
    }
  }
  EXPECT_GT(delayed, 0);
  EXPECT_GT(fresh, 0);
  // In the ego's frame: the same sweeps moved by the same poses, which become the identity.
  CooperativeSampling in_ego = sampling;
  in_ego.feature_frame = FeatureFrame::kEgo;
  in_ego.calibrated_share = 0.0;  // every map where the believed pose puts it: unwarped
  for (std::uint64_t seed = 0; seed < 4; ++seed) {
    const DetectorSample own = CooperativeTrainingSample(now, 0, config, sampling, seed, {&then});
    const DetectorSample moved = CooperativeTrainingSample(now, 0, config, in_ego, seed, {&then});
    ASSERT_EQ(moved.senders.size(), own.senders.size());
    for (std::size_t j = 0; j < own.senders.size(); ++j) {
      const DetectorSample::Sender &a = own.senders[j], &b = moved.senders[j];
      EXPECT_EQ(b.x_m, 0.0);
      EXPECT_EQ(b.y_m, 0.0);
      EXPECT_EQ(b.yaw, 0.0);
      EXPECT_EQ(b.delay_s, a.delay_s);
      EXPECT_FALSE(a.pose_confirmed);  // at the believed pose: as no aligner confirmed it
      EXPECT_FALSE(b.pose_confirmed);
      ASSERT_EQ(b.x.size(), a.x.size());
      const double c = std::cos(a.yaw), s = std::sin(a.yaw);
      for (std::size_t i = 0; i < a.x.size(); i += 97) {
        EXPECT_NEAR(b.x[i], c * a.x[i] - s * a.y[i] + a.x_m, 1e-4);
        EXPECT_NEAR(b.y[i], s * a.x[i] + c * a.y[i] + a.y_m, 1e-4);
        EXPECT_EQ(b.z[i], a.z[i]);
      }
    }
  }
  // Placed as a calibrating aligner would (no residual): under pose noise the moved sweep's map
  // is warped to where the true pose puts each point.
  CooperativeSampling calibrated = in_ego;
  calibrated.sigma_min = calibrated.sigma_max = 0.3;
  calibrated.calibrated_share = 1.0, calibrated.residual_sigma = 0.0;
  for (std::uint64_t seed = 0; seed < 4; ++seed) {
    const DetectorSample own = CooperativeTrainingSample(now, 0, config, sampling, seed, {&then});
    const DetectorSample moved =
        CooperativeTrainingSample(now, 0, config, calibrated, seed, {&then});
    for (std::size_t j = 0; j < own.senders.size(); ++j) {
      const DetectorSample::Sender &a = own.senders[j], &b = moved.senders[j];
      // The true pose of the sender in the ego's frame (the ego sits at the origin).
      const double tx = a.infrastructure ? 10.0 : a.delay_s > 0 ? 28.5 : 30.0;
      const double ty = a.infrastructure ? -12.0 : 2.0, tyaw = a.infrastructure ? 0.5 : M_PI;
      EXPECT_GT(std::hypot(b.x_m, b.y_m) + std::abs(b.yaw), 1e-3);  // a real warp
      EXPECT_TRUE(b.pose_confirmed);
      const double c = std::cos(b.yaw), s = std::sin(b.yaw);
      const double ct = std::cos(tyaw), st = std::sin(tyaw);
      for (std::size_t i = 0; i < a.x.size(); i += 97) {
        EXPECT_NEAR(c * b.x[i] - s * b.y[i] + b.x_m, ct * a.x[i] - st * a.y[i] + tx, 1e-3);
        EXPECT_NEAR(s * b.x[i] + c * b.y[i] + b.y_m, st * a.x[i] + ct * a.y[i] + ty, 1e-3);
      }
    }
  }
  // Without the frame of t - 1 every sender sends its sweep of now.
  for (std::uint64_t seed = 0; seed < 4; ++seed) {
    for (const auto& sender : CooperativeTrainingSample(now, 0, config, sampling, seed).senders) {
      EXPECT_EQ(sender.delay_s, 0.0);
    }
  }
}

}  // namespace
}  // namespace codiff::pipeline
