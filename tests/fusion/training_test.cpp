// Training a feature-fusion method on a tiny detector: the fit falls on a few cooperative frames
// in which the ego sees half of the scene and a sender, placed at a known pose, sees all of it.
#include "pipeline/fusion/training.h"

#include <gtest/gtest.h>

#include <cmath>

#include "pipeline/fusion/intermediate.h"
#include "sim/error.h"
#include "tests/detector/synthetic_sample.h"
#include "tests/detector/tiny_detector.h"

namespace codiff::pipeline::fusion {
namespace {

// The scene of SyntheticSample(seed): the ego keeps its points with y < 0, the sender at
// (x_m, y_m, yaw) in the ego's G has every point, in its own G.
DetectorSample CooperativeFrame(std::uint64_t seed) {
  const DetectorSample scene = SyntheticSample(seed, 4);
  DetectorSample ego;
  ego.boxes = scene.boxes;
  DetectorSample::Sender sender;
  sender.x_m = 3.0, sender.y_m = 2.0, sender.yaw = 0.4;
  const double c = std::cos(sender.yaw), s = std::sin(sender.yaw);
  for (std::size_t i = 0; i < scene.x.size(); ++i) {
    const double dx = scene.x[i] - sender.x_m, dy = scene.y[i] - sender.y_m;
    sender.x.push_back(static_cast<float>(c * dx + s * dy));
    sender.y.push_back(static_cast<float>(-s * dx + c * dy));
    sender.z.push_back(scene.z[i]), sender.intensity.push_back(scene.intensity[i]);
    if (scene.y[i] >= 0) continue;
    ego.x.push_back(scene.x[i]), ego.y.push_back(scene.y[i]);
    ego.z.push_back(scene.z[i]), ego.intensity.push_back(scene.intensity[i]);
  }
  ego.senders.push_back(std::move(sender));
  return ego;
}

TEST(FusionTraining, ATinyCooperativeModelsFitFalls) {
  std::vector<DetectorSample> frames;
  for (int i = 0; i < 4; ++i) frames.push_back(CooperativeFrame(200 + i));
  for (const std::string& method : IntermediateMethods()) {
    SCOPED_TRACE(method);
    DetectorConfig config = TinyDetectorConfig(16);
    config.network.layers = {2, 2, 2};
    if (method == "v2vnet" || method == "v2xvit") config.trained_for = method;
    Detector detector(config, 11);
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
  const Detector detector(TinyDetectorConfig(8), 1);
  EXPECT_THROW(MakeTrainingFusion(detector, "where2comm"), Error);
  // The learnt layers exist only in a detector configured for them.
  EXPECT_THROW(MakeTrainingFusion(detector, "v2vnet"), Error);
  EXPECT_THROW(MakeTrainingFusion(detector, "v2xvit"), Error);
}

}  // namespace
}  // namespace codiff::pipeline::fusion
