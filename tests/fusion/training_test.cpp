// Training a feature-fusion method on a tiny detector: the fit falls on a few cooperative frames
// in which the ego sees half of the scene and a sender, placed at a known pose, sees all of it.
#include "pipeline/fusion/training.h"

#include <gtest/gtest.h>

#include <cmath>

#include "pipeline/fusion/intermediate.h"
#include "sim/base/error.h"
#include "tests/detector/synthetic_sample.h"
#include "tests/detector/tiny_detector.h"

namespace codiff::pipeline::fusion {
namespace {

TEST(FusionTraining, ATinyCooperativeModelsFitFalls) {
  std::vector<DetectorSample> frames;
  for (int i = 0; i < 4; ++i) frames.push_back(SyntheticCooperativeSample(200 + i));
  for (const std::string& method : IntermediateMethods()) {
    SCOPED_TRACE(method);
    if (method.rfind("codiff", 0) == 0) continue;  // trained by its own stages (tests/tcm)
    if (method == "fcooper-mc") continue;          // runs on fcooper's weights
    DetectorConfig config = TinyDetectorConfig(16);
    config.network.layers = {2, 2, 2};
    if (method == "v2vnet" || method == "v2xvit") config.trained_for = method;
    Detector detector = MakeMethodDetector(config, 11);
    TrainConfig train;
    train.steps = 60;
    train.warmup_steps = 10;
    train.learning_rate = 3e-3;
    DetectorTrainer trainer(&detector, train, MakeTrainingFusion(detector, method));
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
