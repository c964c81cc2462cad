// The TCM's stages on a tiny detector: each trains its own part and nothing else, stage ae's
// reconstruction improves, a resumed run continues exactly, and wrong inputs are refused.
#include "pipeline/tcm/tcm_trainer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>

#include "pipeline/detector/network.h"
#include "pipeline/fusion/intermediate.h"
#include "sim/base/error.h"
#include "tests/detector/damaged_weights.h"
#include "tests/detector/synthetic_sample.h"
#include "tests/detector/tiny_detector.h"

namespace codiff::pipeline::tcm {
namespace {

using fusion::MakeMethodDetector;

// SyntheticCooperativeSample(seed) with the message's pose off by 0.5 m and 2 degrees (its
// truth keeps the true pose).
DetectorSample CooperativeFrame(std::uint64_t seed) {
  DetectorSample s = SyntheticCooperativeSample(seed);
  s.senders[0].x_m += 0.5, s.senders[0].yaw += 2 * M_PI / 180;
  return s;
}

DetectorConfig CodiffConfig() {
  DetectorConfig c = TinyDetectorConfig(16);  // 48 feature channels
  c.trained_for = "codiff";
  c.tcm.compression_rate = 8;
  c.tcm.slots = 3;
  c.tcm.width = 8;
  c.tcm.timesteps = 100;
  c.tcm.start_step = 30;
  return c;
}

TrainConfig Train(int steps) {
  TrainConfig t;
  t.steps = steps;
  t.warmup_steps = 2;
  t.learning_rate = 3e-3;
  return t;
}

std::map<std::string, torch::Tensor> Parameters(const Detector& d) {
  std::map<std::string, torch::Tensor> out;
  for (const auto& p : net::Network(d).named_parameters()) out[p.key()] = p.value().clone();
  return out;
}

TEST(TcmTrainer, EachStageTrainsItsOwnPartOnly) {
  const std::vector<DetectorSample> batch{CooperativeFrame(1), CooperativeFrame(2)};
  const std::map<TcmStage, std::string> prefix{{TcmStage::kAutoencoder, "tcm.codec."},
                                               {TcmStage::kDiffusion, "tcm.denoiser."},
                                               {TcmStage::kFinetune, "_head."}};
  for (const auto& [stage, part] : prefix) {
    SCOPED_TRACE(TcmStageName(stage));
    DetectorConfig config = CodiffConfig();
    // Stage diffusion twice: noised from its target (DDPM's) and from the base.
    for (const char* noised_from : {"target", "base"}) {
      if (stage != TcmStage::kDiffusion && std::string(noised_from) == "base") continue;
      SCOPED_TRACE(noised_from);
      config.tcm.target = stage == TcmStage::kDiffusion ? "truth" : "fused";
      config.tcm.noised_from = noised_from;
      Detector detector = MakeMethodDetector(config, 3);
      const auto before = Parameters(detector);
      TcmTrainer trainer(&detector, Train(3), stage);
      const TcmStepLosses l = trainer.Step(batch, /*augment=*/false);
      EXPECT_TRUE(std::isfinite(l.total));
      EXPECT_EQ(stage == TcmStage::kAutoencoder, l.compression > 0);
      EXPECT_EQ(stage == TcmStage::kDiffusion, l.diffusion > 0);
      int changed = 0;
      for (const auto& [key, value] : Parameters(detector)) {
        const bool mine = key.find(part) != std::string::npos;
        const bool same = torch::equal(value, before.at(key));
        if (!mine) {
          EXPECT_TRUE(same) << key;
        }
        changed += !same;
      }
      EXPECT_GT(changed, 0);
    }
  }
}

TEST(TcmTrainer, TheAutoencodersReconstructionImproves) {
  std::vector<DetectorSample> frames;
  for (int i = 0; i < 4; ++i) frames.push_back(CooperativeFrame(200 + i));
  DetectorConfig config = CodiffConfig();
  config.tcm.detection_weight = 0;
  Detector detector = MakeMethodDetector(config, 5);
  TcmTrainer trainer(&detector, Train(40), TcmStage::kAutoencoder);
  double first = 0, last = 0;
  for (int step = 0; step < 40; ++step) {
    const double l =
        trainer.Step({frames[(2 * step) % 4], frames[(2 * step + 1) % 4]}, false).compression;
    if (step < 3) first += l / 3;
    if (step >= 37) last += l / 3;
  }
  EXPECT_LT(last, 0.5 * first);
}

TEST(TcmTrainer, AResumedRunContinuesExactly) {
  const std::vector<DetectorSample> a{CooperativeFrame(1), CooperativeFrame(2)};
  const std::vector<DetectorSample> b{CooperativeFrame(3), CooperativeFrame(4)};
  const std::string path =
      (std::filesystem::temp_directory_path() / "codiff_tcm_checkpoint_test.pt").string();
  Detector straight = MakeMethodDetector(CodiffConfig(), 7);
  Detector resumed = MakeMethodDetector(CodiffConfig(), 7);
  {
    TcmTrainer trainer(&straight, Train(4), TcmStage::kDiffusion);
    trainer.Step(a), trainer.Step(b);
    trainer.SaveCheckpoint(path);
    trainer.Step(a);
  }
  {
    TcmTrainer trainer(&resumed, Train(4), TcmStage::kDiffusion);
    trainer.LoadCheckpoint(path);
    EXPECT_EQ(trainer.step(), 2);
    trainer.Step(a);
  }
  for (const auto& [key, value] : Parameters(straight)) {
    EXPECT_TRUE(torch::equal(value, Parameters(resumed).at(key))) << key;
  }
  // Another stage does not resume it.
  Detector other = MakeMethodDetector(CodiffConfig(), 7);
  TcmTrainer finetune(&other, Train(4), TcmStage::kFinetune);
  EXPECT_THROW(finetune.LoadCheckpoint(path), Error);
  std::filesystem::remove(path);
}

// Regression: a checkpoint whose TorchScript source is damaged escaped as an internal error.
TEST(TcmTrainer, ADamagedCheckpointIsAnErrorNamingTheFile) {
  const std::string good =
      (std::filesystem::temp_directory_path() / "codiff_tcm_checkpoint_good.pt").string();
  const std::string damaged =
      (std::filesystem::temp_directory_path() / "codiff_tcm_checkpoint_damaged.pt").string();
  Detector detector = MakeMethodDetector(CodiffConfig(), 7);
  TcmTrainer trainer(&detector, Train(4), TcmStage::kDiffusion);
  trainer.SaveCheckpoint(good);
  testing_weights::WriteWithDamagedTorchScript(good, damaged);
  EXPECT_EQ(testing_weights::ErrorOf([&] { trainer.LoadCheckpoint(damaged); }),
            damaged + ": not a readable checkpoint (corrupt or truncated)");
  std::filesystem::remove(good);
  std::filesystem::remove(damaged);
}

TEST(TcmTrainer, RefusesWeightsWithoutTheTcmAndSamplesWithoutTruth) {
  Detector plain = MakeMethodDetector(TinyDetectorConfig(16), 1);
  EXPECT_THROW(TcmTrainer(&plain, Train(2), TcmStage::kAutoencoder), Error);
  DetectorConfig config = CodiffConfig();
  config.tcm.target = "truth";
  Detector detector = MakeMethodDetector(config, 1);
  TcmTrainer trainer(&detector, Train(2), TcmStage::kDiffusion);
  DetectorSample no_truth = CooperativeFrame(1);
  no_truth.senders[0].truth = {};
  EXPECT_THROW(trainer.Step({no_truth}, false), Error);
  EXPECT_THROW(ParseTcmStage("vae", "--stage"), Error);
}

}  // namespace
}  // namespace codiff::pipeline::tcm
