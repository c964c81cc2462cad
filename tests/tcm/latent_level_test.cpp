// The TCM's arms on a latent level: the bridge's forward process and posterior step have their
// stated marginals, samplers given the exact answer return it, a cached record equals the one
// computed live, a level of other weights or a damaged shard is refused by name, a level grows and
// resumes shard by shard, and a resumed denoiser training equals an uninterrupted one.
#include "pipeline/tcm/latent_level.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <functional>

#include "pipeline/detector/network.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/tcm/diffusion.h"
#include "pipeline/tcm/latent_records.h"
#include "pipeline/tcm/latent_trainer.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "tests/cache/made_up_frames.h"
#include "tests/detector/tiny_detector.h"
#include "tests/error_text.h"

namespace codiff::pipeline::tcm {
namespace {

namespace fs = std::filesystem;

std::string Scratch(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/codiff_latent_test_" +
                          std::to_string(Fnv1a(CODIFF_BINARY_DIR) % 1000000007ULL) + "/" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string ErrorOf(const std::function<void()>& f) { return ErrorText(f, "(no error)"); }

// n draws of x_s for one latent of 1 element: their mean and variance against the stated ones,
// within 5 standard errors (the variance's standard error is σ² √(2 / n) for Gaussian draws).
TEST(Bridge, ForwardProcessAndPosteriorStepHaveTheirMarginals) {
  const std::int64_t n = 40000;
  torch::manual_seed(11);
  const torch::Tensor x0 = torch::full({n, 1}, 0.7), y = torch::full({n, 1}, -1.3);
  const double eta = 0.5;
  for (double s : {0.1, 0.5, 0.9}) {
    SCOPED_TRACE(s);
    const torch::Tensor x_s =
        BridgeNoise(x0, y, torch::randn({n, 1}), std::vector<double>(n, s), eta);
    const double var = eta * eta * s * (1 - s);
    EXPECT_NEAR(x_s.mean().item<double>(), (1 - s) * 0.7 + s * -1.3, 5 * std::sqrt(var / n));
    EXPECT_NEAR(x_s.var().item<double>(), var, 5 * var * std::sqrt(2.0 / n));
    // One posterior step to s' with the exact x0 lands on the bridge's marginal at s'.
    const double s_next = s / 3;
    const torch::Tensor next = BridgeStep(x_s, x0, s, s_next, eta, torch::randn({n, 1}));
    const double var_next = eta * eta * s_next * (1 - s_next);
    EXPECT_NEAR(next.mean().item<double>(), (1 - s_next) * 0.7 + s_next * -1.3,
                5 * std::sqrt(var_next / n));
    EXPECT_NEAR(next.var().item<double>(), var_next, 5 * var_next * std::sqrt(2.0 / n));
  }
  // s = 1 is y itself, s = 0 is x0, whatever the noise.
  const torch::Tensor eps = torch::randn({n, 1});
  EXPECT_TRUE(torch::equal(BridgeNoise(x0, y, eps, std::vector<double>(n, 1.0), eta), y));
  EXPECT_TRUE(torch::equal(BridgeNoise(x0, y, eps, std::vector<double>(n, 0.0), eta), x0));
  EXPECT_NE(ErrorOf([&] {
              BridgeNoise(x0, y, eps, std::vector<double>(n, 1.5), eta);
            }).find("outside [0, 1]"),
            std::string::npos);
}

TEST(Bridge, ASamplerGivenTheExactCleanLatentReturnsIt) {
  torch::manual_seed(3);
  const torch::Tensor x0 = torch::randn({1, 2, 4, 4}), y = torch::randn({1, 2, 4, 4});
  int calls = 0;
  auto exact = [&](const torch::Tensor&, double) {
    ++calls;
    return x0;
  };
  for (int k : {1, 4, 8}) {
    calls = 0;
    EXPECT_TRUE(torch::allclose(SampleBridge(exact, y, k, 0.3, 5), x0));
    EXPECT_EQ(calls, k);
  }
}

TEST(Diffusion, AtTStartTheInputHasTheScheduleVarianceAndTheExactNoiseGivesX0InOneStep) {
  const NoiseSchedule schedule = NoiseSchedule::Cosine(1000);
  torch::manual_seed(5);
  const std::int64_t n = 40000;
  for (int t : {300, 600, 900}) {  // (at 999 ᾱ ≈ 0: x̂0 divides fp32 rounding by √ᾱ)
    SCOPED_TRACE(t);
    const torch::Tensor x0 = torch::randn({n, 1});
    const torch::Tensor eps = torch::randn({n, 1});
    // The run-time start: a unit-variance latent noised to t keeps unit variance, of which
    // 1 − ᾱ_t is noise.
    const torch::Tensor x_t = AddNoise(schedule, x0, eps, t);
    const torch::Tensor noise_part = x_t - std::sqrt(schedule.alpha_bar(t)) * x0;
    const double var = 1 - schedule.alpha_bar(t);
    EXPECT_NEAR(noise_part.var().item<double>(), var, 5 * var * std::sqrt(2.0 / n));
    const Denoiser exact = [&](const torch::Tensor&, int) { return eps; };
    EXPECT_TRUE(
        torch::allclose(Sample(Sampler::kDdim, schedule, exact, x_t, t, 1, 1), x0, 1e-4, 1e-4));
  }
  // min-SNR-γ: 1 where the SNR is below γ, γ / SNR above.
  const int noisy = 900, clean = 10;
  EXPECT_DOUBLE_EQ(MinSnrWeight(schedule, noisy, 5), 1.0);
  const double snr = schedule.alpha_bar(clean) / (1 - schedule.alpha_bar(clean));
  EXPECT_NEAR(MinSnrWeight(schedule, clean, 5), 5 / snr, 1e-12);
}

DetectorConfig CodiffConfig(const std::string& process, const std::string& condition) {
  DetectorConfig c = TinyDetectorConfig(16);  // 48 feature channels
  c.trained_for = "codiff";
  c.tcm.compression_rate = 8;
  c.tcm.slots = 3;
  c.tcm.width = 8;
  c.tcm.attention = true;
  c.tcm.timesteps = 100;
  c.tcm.start_step = 60;
  c.tcm.process = process;
  c.tcm.condition = condition;
  c.tcm.sampling_steps = process == "regressor" ? 1 : 2;
  return c;
}

// A frame cache of three made-up episodes (every tick with the one before as history).
std::string MadeUpCache(const std::string& name) {
  const std::string dir = Scratch(name);
  BuildSpec spec;
  spec.scenarios = {
      sim::LoadScenario(std::string(CODIFF_SOURCE_DIR) + "/scenarios/intersection.yaml")};
  spec.first_seed = 50;
  spec.episodes = 3;
  spec.episode_frames = 11;
  spec.history_ticks = 1;
  MadeUpEpisodes made;
  BuildPoints(dir, spec, made.maker());
  return dir;
}

LatentSpec SpecOf(const std::string& cache, std::int64_t records) {
  LatentSpec spec;
  spec.caches = {cache};
  spec.sampling.sigma_min = 0.2, spec.sampling.sigma_max = 0.6;
  spec.sampling.max_delay_frames = 1;
  spec.seed = 9;
  spec.records = records;
  spec.records_per_shard = 2;
  return spec;
}

TEST(LatentLevel, ARecordReadBackEqualsTheOneComputedLiveUpToFp16) {
  const std::string cache = MadeUpCache("live");
  Detector detector = fusion::MakeMethodDetector(CodiffConfig("bridge", "meta"), 3);
  const std::string dir = Scratch("live_level");
  const LatentBuildReport built = BuildLatents(&detector, SpecOf(cache, 3), dir);
  EXPECT_EQ(built.built, 3);
  const auto level = LatentLevel::Open(dir, detector);
  ASSERT_EQ(level->size(), 3);
  // Records 0 and 2 live: the samples BuildLatents drew for them, recomputed, rounded to fp16
  // as stored, equal the stored ones bit for bit.
  for (std::int64_t r : {0, 2}) {
    const LatentRecord live =
        LatentRecordOf(&detector, RecordSampleOf(detector, SpecOf(cache, 3), r));
    EXPECT_TRUE(
        torch::equal(JoinRecord(live), level->records().stored[static_cast<std::size_t>(r)]))
        << r;
  }
  const LatentRecord stored = RecordOf(*level, 0);
  for (const torch::Tensor& t : {stored.z_base, stored.z_truth, stored.condition.latents}) {
    EXPECT_TRUE(torch::isfinite(t).all().item<bool>());
  }
  EXPECT_GT((stored.z_truth - stored.z_base).abs().max().item<double>(), 0.0);  // σ ≥ 0.2
  EXPECT_EQ(stored.condition.extras.size(2), kMetaPlanes);
  // The ego's slot: age 0, confirmed, observing; empty slots are zero.
  EXPECT_EQ(stored.condition.extras[0][0][0].abs().max().item<double>(), 0.0);
  EXPECT_EQ(stored.condition.extras[0][0][1].min().item<double>(), 1.0);
}

TEST(LatentLevel, OtherWeightsADamagedShardAndAnotherFormatAreRefusedByName) {
  const std::string cache = MadeUpCache("refuse");
  Detector detector = fusion::MakeMethodDetector(CodiffConfig("bridge", "meta"), 3);
  const std::string dir = Scratch("refuse_level");
  BuildLatents(&detector, SpecOf(cache, 4), dir);
  // Another denoiser reads the same level (the records do not depend on it) ...
  Detector other_denoiser = fusion::MakeMethodDetector(CodiffConfig("ddpm", "concat"), 4);
  {
    torch::NoGradGuard no_grad;
    for (auto& p : net::Network(other_denoiser).named_parameters()) {
      if (p.key().rfind("tcm.denoiser.", 0) != 0) {
        p.value().copy_(*net::Network(detector).named_parameters().find(p.key()));
      }
    }
    for (auto& b : net::Network(other_denoiser).named_buffers()) {
      b.value().copy_(*net::Network(detector).named_buffers().find(b.key()));
    }
  }
  EXPECT_EQ(LatentLevel::Open(dir, other_denoiser)->size(), 4);
  // ... other frozen weights do not.
  Detector other = fusion::MakeMethodDetector(CodiffConfig("bridge", "meta"), 5);
  const std::string weights = ErrorOf([&] { LatentLevel::Open(dir, other); });
  EXPECT_NE(weights.find("frozen weights (encoder, base fusion, codec) (cache: "),
            std::string::npos)
      << weights;
  EXPECT_NE(ErrorOf([&] { BuildLatents(&other, SpecOf(cache, 4), dir); }).find("frozen weights"),
            std::string::npos);
  // A flipped byte in a shard names the shard.
  std::string bytes = ReadFileOrThrow(dir + "/shard-00001.pt");
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 1);
  WriteFileAtomically(dir + "/shard-00001.pt", bytes);
  const std::string damaged = ErrorOf([&] { LatentLevel::Open(dir, detector); });
  EXPECT_NE(damaged.find(dir + "/shard-00001.pt: damaged shard"), std::string::npos) << damaged;
  // Another format, before anything is read.
  std::string manifest = ReadFileOrThrow(dir + "/latents.json");
  manifest.replace(manifest.find(kLatentLevelFormat), std::strlen(kLatentLevelFormat),
                   "codiff-latent-level-0");
  WriteFileAtomically(dir + "/latents.json", manifest);
  EXPECT_NE(ErrorOf([&] {
              LatentLevel::Open(dir, detector);
            }).find("latent level format \"codiff-latent-level-0\""),
            std::string::npos);
}

TEST(LatentLevel, GrowsShardByShardAndEqualsALevelBuiltAtOnce) {
  const std::string cache = MadeUpCache("grow");
  Detector detector = fusion::MakeMethodDetector(CodiffConfig("bridge", "meta"), 3);
  const std::string grown = Scratch("grown"), whole = Scratch("whole");
  EXPECT_EQ(BuildLatents(&detector, SpecOf(cache, 2), grown).built, 2);
  const LatentBuildReport more = BuildLatents(&detector, SpecOf(cache, 5), grown);
  EXPECT_EQ(more.kept, 2);
  EXPECT_EQ(more.built, 3);
  BuildLatents(&detector, SpecOf(cache, 5), whole);
  for (const char* shard : {"shard-00000.pt", "shard-00001.pt", "shard-00002.pt"}) {
    EXPECT_EQ(ReadFileOrThrow(grown + "/" + shard), ReadFileOrThrow(whole + "/" + shard)) << shard;
  }
}

std::vector<float> DenoiserWeights(const Detector& d) {
  std::vector<float> out;
  for (const auto& p : net::Network(d).named_parameters()) {
    if (p.key().rfind("tcm.denoiser.", 0) != 0) continue;
    const torch::Tensor flat = p.value().detach().flatten().contiguous();
    out.insert(out.end(), flat.data_ptr<float>(), flat.data_ptr<float>() + flat.numel());
  }
  return out;
}

TEST(LatentTrainer, EveryArmTrainsTheDenoiserAloneAndAResumedRunEqualsAnUninterruptedOne) {
  const std::string cache = MadeUpCache("train");
  const std::string dir = Scratch("train_level");
  {
    Detector maker = fusion::MakeMethodDetector(CodiffConfig("bridge", "meta"), 3);
    BuildLatents(&maker, SpecOf(cache, 4), dir);
  }
  TrainConfig train;
  train.steps = 5;
  train.batch_size = 2;
  train.warmup_steps = 2;
  train.learning_rate = 3e-3;
  train.ema_decay = 0.9;
  for (const char* process : {"ddpm", "bridge", "regressor"}) {
    for (const char* condition : {"meta", "none"}) {
      SCOPED_TRACE(std::string(process) + " " + condition);
      DetectorConfig config = CodiffConfig(process, condition);
      config.tcm.min_snr_gamma = 5;
      config.tcm.target = "truth";
      Detector detector = fusion::MakeMethodDetector(CodiffConfig("bridge", "meta"), 3);
      Detector trained = fusion::MakeMethodDetector(config, 3);
      trained.CopyWeightsFrom(detector, "the level's weights");
      const auto level = LatentLevel::Open(dir, trained);
      const std::string encoder_before = FrozenPartsDigest(trained);
      LatentTrainer uninterrupted(&trained, train, level, 8);
      for (int i = 0; i < 5; ++i) EXPECT_TRUE(std::isfinite(uninterrupted.Step().loss));
      EXPECT_EQ(FrozenPartsDigest(trained), encoder_before);
      const std::vector<float> straight = DenoiserWeights(trained);
      EXPECT_TRUE(std::isfinite(uninterrupted.Validate(*level, 2).ratio()));

      Detector resumed = fusion::MakeMethodDetector(config, 3);
      resumed.CopyWeightsFrom(detector, "the level's weights");
      const std::string checkpoint = Scratch("ckpt") + "/checkpoint.pt";
      {
        LatentTrainer first(&resumed, train, level, 8);
        for (int i = 0; i < 3; ++i) first.Step();
        first.SaveCheckpoint(checkpoint);
      }
      Detector restarted = fusion::MakeMethodDetector(config, 3);
      restarted.CopyWeightsFrom(detector, "the level's weights");
      LatentTrainer second(&restarted, train, level, 8);
      second.LoadCheckpoint(checkpoint);
      EXPECT_EQ(second.step(), 3);
      for (int i = 0; i < 2; ++i) second.Step();
      EXPECT_EQ(DenoiserWeights(restarted), straight);
    }
  }
}

}  // namespace
}  // namespace codiff::pipeline::tcm
