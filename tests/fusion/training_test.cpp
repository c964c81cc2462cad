// Training a feature-fusion method on a tiny detector: the fit falls on a few cooperative frames
// in which the ego sees half of the scene and a sender, placed at a known pose, sees all of it.
#include "pipeline/fusion/training.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <optional>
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

// A fusion that records what the trainer hands it and fuses nothing: the samples' own maps pass
// through to the heads.
class RecordingFusion final : public net::BatchFusion {
 public:
  explicit RecordingFusion(bool scales) : scales_(scales) {}
  bool fuses_scales() const override { return scales_; }
  torch::Tensor Fuse(const torch::Tensor& features, const std::vector<DetectorSample>&,
                     const net::SenderMaps* senders) const override {
    Record({features}, senders);
    return features;
  }
  std::vector<torch::Tensor> FuseScales(const std::vector<torch::Tensor>& scales,
                                        const std::vector<DetectorSample>&,
                                        const net::SenderMaps* senders) const override {
    Record(scales, senders);
    return scales;
  }
  mutable std::vector<torch::Tensor> own;       ///< per map: [B, C, ny, nx]
  mutable std::optional<net::SenderMaps> seen;  ///< null when given none

 private:
  void Record(const std::vector<torch::Tensor>& maps, const net::SenderMaps* given) const {
    own.clear();
    for (const torch::Tensor& m : maps) own.push_back(m.detach().clone());
    seen.reset();
    if (given) seen = *given;
  }
  bool scales_;
};

// Two samples that send each other their own sweeps (in the ego's frame, the identity as pose),
// the first with an empty sender before it: in the joint pass each sender's map must be the row
// of the other sample's own sweep, whatever batch norm's batch statistics are (they act on every
// row alike), and carry gradients; the empty sender gets no map. Frozen, the fusion is given
// none.
TEST(FusionTraining, EndToEndEachSendersMapIsItsOwnSweepsRowWithGradients) {
  DetectorSample a = SyntheticCooperativeSample(300), b = SyntheticCooperativeSample(301);
  DetectorSample::Sender empty, of_a, of_b;
  of_a.x = a.x, of_a.y = a.y, of_a.z = a.z, of_a.intensity = a.intensity;
  of_b.x = b.x, of_b.y = b.y, of_b.z = b.z, of_b.intensity = b.intensity;
  a.senders = {empty, of_b};
  b.senders = {of_a};
  for (const bool scales : {false, true}) {
    SCOPED_TRACE(scales ? "every scale" : "the neck's map");
    Detector detector = TinyMethodDetector("fcooper");
    auto fusion = std::make_shared<RecordingFusion>(scales);
    DetectorTrainer trainer(&detector, TrainConfig{}, fusion);
    trainer.TrainSendersEndToEnd(true);
    ASSERT_TRUE(std::isfinite(trainer.Step({a, b}, /*augment=*/false).total));
    ASSERT_TRUE(fusion->seen.has_value());
    const net::SenderMaps& got = *fusion->seen;
    ASSERT_EQ(got.size(), 2u);
    ASSERT_EQ(got[0].size(), 2u);
    ASSERT_EQ(got[1].size(), 1u);
    EXPECT_TRUE(got[0][0].empty());
    ASSERT_EQ(got[0][1].size(), fusion->own.size());
    ASSERT_EQ(got[1][0].size(), fusion->own.size());
    for (std::size_t m = 0; m < fusion->own.size(); ++m) {
      EXPECT_TRUE(got[0][1][m].requires_grad());
      EXPECT_TRUE(torch::allclose(got[0][1][m].detach(), fusion->own[m][1], 1e-5, 1e-6));
      EXPECT_TRUE(torch::allclose(got[1][0][m].detach(), fusion->own[m][0], 1e-5, 1e-6));
    }
    trainer.TrainSendersEndToEnd(false);
    trainer.Step({a, b}, /*augment=*/false);
    EXPECT_FALSE(fusion->seen.has_value());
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
