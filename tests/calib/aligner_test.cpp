#include "pipeline/calib/aligner.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "pipeline/calib/se2.h"
#include "sim/base/error.h"
#include "synthetic_scene.h"

namespace codiff::pipeline::calib {
namespace {

using testing::MakeScene;
using testing::RelativeError;
using testing::SceneOptions;
using testing::SyntheticScene;

// Adds (dx, dy, dyaw°) to the received pose of sender j.
void Offset(SyntheticScene* scene, int j, double dx, double dy, double dyaw_deg) {
  sim::PlanarPose& pose = scene->messages[j].pose;
  pose.position += Eigen::Vector3d(dx, dy, 0.0);
  pose.yaw = WrapAngle(pose.yaw + dyaw_deg * M_PI / 180.0);
}

// Noise-free boxes seen by everyone; senders 1 and 2 received with known offsets.
SyntheticScene OffsetScene(int objects = 8, std::uint64_t seed = 1) {
  SceneOptions options;
  options.objects = objects;
  options.half_extent = 25.0;
  options.agent_spread = 15.0;
  options.seed = seed;
  SyntheticScene scene = MakeScene(options);
  Offset(&scene, 1, 0.6, -0.4, 0.8);
  Offset(&scene, 2, -0.5, 0.3, -0.6);
  return scene;
}

// The prior on the received pose pulls the solution towards the offset by about
// prior information / box information ≈ 1e-12 / 25 per box: far below 1e-9.
CalibrationConfig WithoutPrior() {
  CalibrationConfig config;
  config.prior_sigma_t = 1e6;
  config.prior_sigma_r_deg = 1e6;
  return config;
}

TEST(Calibrate, RecoversAKnownOffsetExactlyOnNoiseFreeBoxes) {
  for (const char* name : {"pcm", "roco", "coalign"}) {
    for (const int rounds : {0, 2}) {
      CalibrationConfig config = WithoutPrior();
      config.rematch_rounds = rounds;
      const SyntheticScene scene = OffsetScene();
      const CalibrationResult result = MakeAligner(name, config)->Calibrate(scene.messages);
      ASSERT_EQ(result.agents.size(), 3u);
      EXPECT_EQ(result.agents[0].corrected.position, scene.messages[0].pose.position);
      for (int j = 1; j < 3; ++j) {
        const AgentCalibration& agent = result.agents[j];
        EXPECT_EQ(agent.fallback, Fallback::kNone) << name << ": " << agent.reason;
        EXPECT_EQ(agent.matches.size(), 8u) << name;
        const testing::PoseError error = RelativeError(scene, result, j);
        EXPECT_LT(error.metres, 1e-6) << name << " agent " << j;
        EXPECT_LT(error.degrees, 1e-6) << name << " agent " << j;
        EXPECT_EQ(agent.corrected.position.z(), agent.received.position.z());
      }
    }
  }
}

TEST(Calibrate, NoneReturnsTheReceivedPoses) {
  const SyntheticScene scene = OffsetScene();
  const CalibrationResult result = MakeAligner("none", {})->Calibrate(scene.messages);
  for (std::size_t j = 0; j < 3; ++j) {
    EXPECT_EQ(result.agents[j].corrected.position, scene.messages[j].pose.position);
    EXPECT_EQ(result.agents[j].fallback, Fallback::kNone);
  }
}

TEST(Calibrate, IgnoresSpoofedBoxesThatMatchNothing) {
  SyntheticScene scene = OffsetScene(10);
  Rng rng(99);
  const int genuine = static_cast<int>(scene.messages[1].boxes.size());
  for (int added = 0; added < 8;) {
    const Pose2d spoof_w = testing::RandomPose(&rng, 40.0);
    bool far = true;
    for (const Pose2d& object : scene.objects_w) far = far && Distance(object, spoof_w) > 5.0;
    if (!far) continue;
    BoxMeasurement box = scene.messages[1].boxes[0];
    const Pose2d l_spoof = Between(scene.lidars_w[1], spoof_w);
    box.box.center = {l_spoof.x, l_spoof.y, -1.0};
    box.box.yaw = l_spoof.theta;
    scene.messages[1].boxes.push_back(box);
    ++added;
  }
  for (const char* name : {"pcm", "roco", "coalign"}) {
    const CalibrationResult result = MakeAligner(name, WithoutPrior())->Calibrate(scene.messages);
    EXPECT_EQ(result.agents[1].fallback, Fallback::kNone) << name;
    for (const auto& [p, q] : result.agents[1].matches) EXPECT_LT(q, genuine) << name;
    EXPECT_LT(RelativeError(scene, result, 1).metres, 1e-6) << name;
    EXPECT_LT(RelativeError(scene, result, 2).metres, 1e-6) << name;
  }
}

TEST(Calibrate, AWrongAgentFallsBackAndTheOthersGoOn) {
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    SceneOptions options;
    options.objects = 20;
    options.box_noise_m = 0.1;
    options.box_noise_deg = 1.0;
    options.seed = seed;
    SyntheticScene scene = MakeScene(options);
    options.seed = seed + 1000;  // agent 2 reports boxes of another scene
    scene.messages[2].boxes = MakeScene(options).messages[2].boxes;
    Offset(&scene, 1, 0.4, -0.3, 0.4);
    const CalibrationResult result = MakeAligner("pcm", {})->Calibrate(scene.messages);
    EXPECT_NE(result.agents[2].fallback, Fallback::kNone)
        << "seed " << seed << ": " << result.agents[2].matches.size() << " matches";
    EXPECT_EQ(result.agents[2].corrected.position, result.agents[2].received.position);
    EXPECT_EQ(result.agents[1].fallback, Fallback::kNone) << result.agents[1].reason;
    EXPECT_LT(RelativeError(scene, result, 1).metres, 0.15) << "seed " << seed;
  }
}

// The ego sees objects 0–5, sender 1 sees `shared` of them and six the ego does not.
TEST(Calibrate, FewerThanThreeMatchesFallBack) {
  for (const int shared : {0, 1, 2}) {
    SyntheticScene scene = OffsetScene(12);
    auto keep = [](std::vector<BoxMeasurement>* boxes, auto predicate) {
      std::vector<BoxMeasurement> kept;
      for (const BoxMeasurement& box : *boxes) {
        if (predicate(box.truth_uid)) kept.push_back(box);
      }
      *boxes = kept;
    };
    keep(&scene.messages[0].boxes, [](int uid) { return uid < 6; });
    keep(&scene.messages[1].boxes, [&](int uid) { return uid < shared || uid >= 6; });
    for (const char* name : {"pcm", "roco"}) {
      const CalibrationResult result = MakeAligner(name, {})->Calibrate(scene.messages);
      const AgentCalibration& agent = result.agents[1];
      EXPECT_EQ(agent.fallback, Fallback::kTooFewMatches) << name << " shared " << shared;
      EXPECT_EQ(static_cast<int>(agent.matches.size()), shared) << name;
      EXPECT_EQ(agent.reason, std::to_string(shared) + " matches < min_matches 3");
      EXPECT_EQ(agent.corrected.position, agent.received.position);
      EXPECT_EQ(result.agents[2].fallback, Fallback::kNone) << name;
    }
  }
}

TEST(Calibrate, CoAlignNeedsMoreThanThreeLandmarks) {
  SyntheticScene scene = OffsetScene(3);
  const CalibrationResult result = MakeAligner("coalign", {})->Calibrate(scene.messages);
  for (int j = 1; j < 3; ++j) {
    EXPECT_EQ(result.agents[j].fallback, Fallback::kTooFewMatches);
    EXPECT_NE(result.agents[j].reason.find("landmarks"), std::string::npos);
  }
}

TEST(Calibrate, CollinearObjectsAreDegenerate) {
  SyntheticScene scene = OffsetScene(8);
  // Everyone sees a queue of six cars in one lane.
  for (std::size_t j = 0; j < scene.messages.size(); ++j) {
    scene.messages[j].boxes.clear();
    for (int k = 0; k < 6; ++k) {
      const Pose2d car_w{-20.0 + 7.0 * k, 3.0 + 0.05 * (k % 2), 0.0};
      const Pose2d l_car = Between(scene.lidars_w[j], car_w);
      BoxMeasurement box;
      box.box.center = {l_car.x, l_car.y, -1.0};
      box.box.yaw = l_car.theta;
      box.box.size = {4.5, 1.9, 1.6};
      scene.messages[j].boxes.push_back(box);
    }
  }
  const CalibrationResult result = MakeAligner("pcm", {})->Calibrate(scene.messages);
  for (int j = 1; j < 3; ++j) {
    EXPECT_EQ(result.agents[j].fallback, Fallback::kDegenerateGeometry) << result.agents[j].reason;
    EXPECT_NE(result.agents[j].reason.find("collinear"), std::string::npos);
  }
}

TEST(Calibrate, InvalidMessagesAreRejectedAlone) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<std::pair<const char*, std::function<void(AgentMessage*)>>> corruptions = {
      {"NaN x", [&](AgentMessage* m) { m->pose.position.x() = nan; }},
      {"inf yaw", [&](AgentMessage* m) { m->pose.yaw = inf; }},
      {"absurd y", [&](AgentMessage* m) { m->pose.position.y() = 1e7; }},
      {"negative size", [&](AgentMessage* m) { m->boxes[2].box.size.y() = -1.9; }},
      {"NaN variance", [&](AgentMessage* m) { m->boxes[0].variance.z() = nan; }},
      {"zero variance", [&](AgentMessage* m) { m->boxes[1].variance.x() = 0.0; }},
      {"inf box centre", [&](AgentMessage* m) { m->boxes[3].box.center.x() = -inf; }},
  };
  for (const auto& [what, corrupt] : corruptions) {
    for (const char* name : {"none", "pcm", "roco", "coalign"}) {
      SyntheticScene scene = OffsetScene();
      corrupt(&scene.messages[1]);
      const CalibrationResult result = MakeAligner(name, WithoutPrior())->Calibrate(scene.messages);
      EXPECT_EQ(result.agents[1].fallback, Fallback::kInvalidMessage) << what << " " << name;
      EXPECT_FALSE(result.agents[1].reason.empty());
      if (std::string(name) != "none") {
        EXPECT_EQ(result.agents[2].fallback, Fallback::kNone) << what << " " << name;
        EXPECT_LT(RelativeError(scene, result, 2).metres, 1e-6) << what << " " << name;
      }
    }
  }
  SyntheticScene scene = OffsetScene();
  scene.messages[0].pose.yaw = nan;  // the ego's own pose: nothing can be calibrated
  const CalibrationResult result = MakeAligner("pcm", {})->Calibrate(scene.messages);
  for (const AgentCalibration& agent : result.agents) {
    EXPECT_EQ(agent.fallback, Fallback::kInvalidMessage);
    EXPECT_NE(agent.reason.find("the ego's own message is invalid"), std::string::npos);
  }
}

TEST(Calibrate, ImplausibleCorrectionsFallBackAndTheRestIsResolved) {
  SyntheticScene scene = OffsetScene();
  Offset(&scene, 2, 0.5, -0.3, 0.6);  // undo sender 2's offset: it needs ~no correction
  CalibrationConfig config = WithoutPrior();
  config.max_correction_m = 0.3;  // sender 1 needs 0.72 m
  for (const char* name : {"pcm", "roco"}) {
    const CalibrationResult result = MakeAligner(name, config)->Calibrate(scene.messages);
    EXPECT_EQ(result.agents[1].fallback, Fallback::kImplausibleCorrection) << name;
    EXPECT_NE(result.agents[1].reason.find("beyond 0.3 m"), std::string::npos)
        << result.agents[1].reason;
    EXPECT_EQ(result.agents[1].corrected.position, result.agents[1].received.position);
    EXPECT_EQ(result.agents[2].fallback, Fallback::kNone) << name;
    EXPECT_LT(RelativeError(scene, result, 2).metres, 1e-6) << name;
  }
}

TEST(Calibrate, SolverFailureFallsBack) {
  CalibrationConfig config;
  config.max_iterations = 1;  // cannot converge from a 0.7 m error in one step of LM
  const SyntheticScene scene = OffsetScene();
  const CalibrationResult result = MakeAligner("pcm", config)->Calibrate(scene.messages);
  for (int j = 1; j < 3; ++j) {
    EXPECT_EQ(result.agents[j].fallback, Fallback::kSolverFailure) << result.solver_report;
    EXPECT_EQ(result.agents[j].corrected.position, result.agents[j].received.position);
  }
}

TEST(Calibrate, ThrowsWithoutMessages) {
  EXPECT_THROW(MakeAligner("pcm", {})->Calibrate({}), Error);
}

TEST(MakeAligner, RejectsUnknownNamesAndBadConfigs) {
  EXPECT_THROW(MakeAligner("icp", {}), Error);
  for (const char* name : {"none", "pcm", "coalign", "roco"}) {
    EXPECT_STREQ(MakeAligner(name, {})->name(), name);
  }
  auto message_of = [](const CalibrationConfig& config) {
    try {
      config.Validate("scenario.yaml");
    } catch (const Error& error) {
      return std::string(error.what());
    }
    return std::string();
  };
  CalibrationConfig config;
  EXPECT_EQ(message_of(config), "");
  config.tau2 = -1.0;
  EXPECT_EQ(message_of(config),
            "scenario.yaml: calibration field 'tau2' must be positive and finite, got -1");
  config = {};
  config.max_iterations = 2000;
  EXPECT_NE(message_of(config).find("'max_iterations' must be in [1, 1000]"), std::string::npos);
  config = {};
  config.prior_sigma_r_deg = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(message_of(config).find("'prior_sigma_r_deg'"), std::string::npos);
  // The names the CLI offers (EdgeSimilarityNames, SimilarityNames) are the ones checked here.
  config = {};
  config.edge_similarity = "x";
  EXPECT_EQ(message_of(config),
            "scenario.yaml: calibration field 'edge_similarity' must be vector | pose, got 'x'");
  config = {};
  config.similarity = "y";
  EXPECT_EQ(message_of(config),
            "scenario.yaml: calibration field 'similarity' must be both | edge | distance | "
            "nearest, got 'y'");
  for (const std::string& name : SimilarityNames()) {
    config.similarity = name;
    EXPECT_EQ(message_of(config), "") << name;
  }
  EXPECT_STREQ(FallbackName(Fallback::kDegenerateGeometry), "degenerate_geometry");
}

// A sender calibrated perfectly against the ego's belief of the capture tick d, carried to t,
// sits where it truly was at d relative to the ego's true pose of t: whatever the ego's own
// errors at d and at t.
TEST(CarryToNow, APerfectCalibrationAtCaptureIsTheTrueRelativePoseNow) {
  auto pose = [](double x, double y, double yaw_deg) {
    sim::PlanarPose p;
    p.position = {x, y, 1.7};
    p.yaw = yaw_deg * M_PI / 180.0;
    return p;
  };
  const sim::PlanarPose ego_d = pose(100, 50, 30), ego_t = pose(101.2, 50.8, 33);  // it drove
  const sim::PlanarPose sender_d = pose(130, 40, -60);
  const sim::PlanarPose believed_d = pose(100.4, 49.7, 30.5), believed_t = pose(100.9, 51.1, 32.6);
  // C(d): the sender's true pose relative to the ego at d, put on the ego's belief of d.
  const sim::PlanarPose calibrated_d = ToPlanarPose(
      Compose(FromPlanarPose(believed_d), Between(FromPlanarPose(ego_d), FromPlanarPose(sender_d))),
      sender_d.position.z());
  const sim::PlanarPose now = CarryToNow(calibrated_d, believed_d, believed_t, ego_d, ego_t);
  const Pose2d seen = Between(FromPlanarPose(believed_t), FromPlanarPose(now));
  const Pose2d truth = Between(FromPlanarPose(ego_t), FromPlanarPose(sender_d));
  EXPECT_NEAR(seen.x, truth.x, 1e-9);
  EXPECT_NEAR(seen.y, truth.y, 1e-9);
  EXPECT_NEAR(std::remainder(seen.theta - truth.theta, 2 * M_PI), 0.0, 1e-12);
  // Without the ego's motion from d to t (1.4 m and 3°) the sender would be placed about as far
  // off as the ego moved: the check above can fail.
  const Pose2d stale = Between(FromPlanarPose(believed_t), FromPlanarPose(calibrated_d));
  EXPECT_GT(std::hypot(stale.x - truth.x, stale.y - truth.y), 0.5);
}

}  // namespace
}  // namespace codiff::pipeline::calib
