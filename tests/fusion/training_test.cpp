// Training a feature-fusion method on a tiny detector: the fit falls on a few cooperative frames
// in which the ego sees half of the scene and a sender, placed at a known pose, sees all of it.
#include "pipeline/fusion/training.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/detector/network.h"
#include "pipeline/fusion/intermediate.h"
#include "sim/base/error.h"
#include "tests/detector/synthetic_sample.h"
#include "tests/detector/tiny_detector.h"

namespace codiff::pipeline::fusion {
namespace {

// The methods a fusion fine-tune trains (CoDiff by its own stages, tests/tcm; fcooper-mc runs on
// fcooper's weights).
std::vector<std::string> TrainedMethods() {
  std::vector<std::string> methods;
  for (const std::string& method : IntermediateMethods()) {
    if (method.rfind("codiff", 0) != 0 && method != "fcooper-mc") methods.push_back(method);
  }
  return methods;
}

Detector TinyMethodDetector(const std::string& method) {
  DetectorConfig config = TinyDetectorConfig(16);
  config.network.layers = {2, 2, 2};
  if (method == "v2vnet" || method == "v2xvit") config.trained_for = method;
  return MakeMethodDetector(config, 11);
}

class FusionTrainingModes : public ::testing::TestWithParam<bool> {};

TEST_P(FusionTrainingModes, ATinyCooperativeModelsFitFalls) {
  std::vector<DetectorSample> frames;
  for (int i = 0; i < 4; ++i) frames.push_back(SyntheticCooperativeSample(200 + i));
  for (const std::string& method : TrainedMethods()) {
    SCOPED_TRACE(method);
    Detector detector = TinyMethodDetector(method);
    const DetectorConfig& config = detector.config();
    TrainConfig train;
    train.steps = 60;
    train.warmup_steps = 10;
    train.learning_rate = 3e-3;
    DetectorTrainer trainer(&detector, train, MakeTrainingFusion(detector, method));
    trainer.TrainSendersEndToEnd(GetParam());
    double first = 0, last = 0;
    for (int step = 0; step < train.steps; ++step) {
      const StepLosses l = trainer.Step({frames[(2 * step) % 4], frames[(2 * step + 1) % 4]},
                                        /*augment=*/step % 2 == 1);
      ASSERT_TRUE(std::isfinite(l.total));
      const double fit = l.heatmap + config.loss.regression_weight * l.box;
      if (step < 5) first += fit / 5;
      if (step >= train.steps - 5) last += fit / 5;
    }
    EXPECT_LT(last, 0.7 * first);
  }
}

INSTANTIATE_TEST_SUITE_P(FrozenAndEndToEnd, FusionTrainingModes, ::testing::Bool(),
                         [](const ::testing::TestParamInfo<bool>& mode) {
                           return mode.param ? "EndToEnd" : "FrozenSenders";
                         });

// An ego that sees nothing, a first sender that sees nothing either and a second that sees the
// scene: the pillar network's weights can only learn through the second sender's pass. Adam
// without weight decay leaves a weight whose gradient is zero exactly where it was, so they move
// if and only if that pass carried gradients (and reached the right row of the joint batch).
TEST(FusionTraining, EndToEndTheSendersEncoderLearnsFromTheEgosLoss) {
  DetectorSample blind = SyntheticCooperativeSample(300);
  blind.x.clear(), blind.y.clear(), blind.z.clear(), blind.intensity.clear();
  DetectorSample::Sender empty;
  empty.x_m = -4.0;
  blind.senders.insert(blind.senders.begin(), empty);
  for (const std::string& method : TrainedMethods()) {
    SCOPED_TRACE(method);
    Detector detector = TinyMethodDetector(method);
    TrainConfig train;
    train.weight_decay = 0.0;
    train.warmup_steps = 1;
    DetectorTrainer trainer(&detector, train, MakeTrainingFusion(detector, method));
    trainer.TrainSendersEndToEnd(true);
    std::vector<std::pair<std::string, torch::Tensor>> before;
    for (const auto& p : net::Network(detector).named_parameters()) {
      if (p.key().rfind("pfn", 0) == 0) before.emplace_back(p.key(), p.value().clone());
    }
    ASSERT_FALSE(before.empty());
    const StepLosses l = trainer.Step({blind}, /*augment=*/false);
    ASSERT_TRUE(std::isfinite(l.total));
    ASSERT_GT(l.objects, 0);
    const auto after = net::Network(detector).named_parameters();
    for (const auto& [key, value] : before) {
      EXPECT_FALSE(torch::equal(value, after[key])) << key;
    }
  }
}

TEST(FusionTraining, UnknownMethodIsAnError) {
  const Detector detector = MakeMethodDetector(TinyDetectorConfig(8), 1);
  EXPECT_THROW(MakeTrainingFusion(detector, "where2comm"), Error);
  // The learnt layers exist only in a detector configured for them.
  EXPECT_THROW(MakeTrainingFusion(detector, "v2vnet"), Error);
  EXPECT_THROW(MakeTrainingFusion(detector, "v2xvit"), Error);
  // CoDiff trains stage by stage (codiff train tcm), not as one fusion fine-tune.
  DetectorConfig config = TinyDetectorConfig(16);
  config.trained_for = "codiff";
  config.tcm.compression_rate = 8;
  EXPECT_THROW(MakeTrainingFusion(MakeMethodDetector(config, 1), "codiff"), Error);
}

}  // namespace
}  // namespace codiff::pipeline::fusion
