#include "pipeline/tcm/latent_trainer.h"

#include <algorithm>
#include <chrono>
#include <filesystem>

#include "pipeline/detector/network.h"
#include "pipeline/fusion/fusion_layers.h"
#include "pipeline/tcm/latent_records.h"
#include "pipeline/tcm/stage_checkpoint.h"
#include "sim/base/error.h"
#include "sim/base/random.h"

namespace codiff::pipeline::tcm {

namespace fs = std::filesystem;

namespace {

// The stage name its checkpoints record.
const char* const kLatentStage = "diffusion on a latent level";

// Records stacked into one batch.
LatentRecord Stack(const std::vector<LatentRecord>& records) {
  std::vector<torch::Tensor> base, truth, latents, masks, extras;
  for (const LatentRecord& r : records) {
    base.push_back(r.z_base), truth.push_back(r.z_truth);
    latents.push_back(r.condition.latents), masks.push_back(r.condition.masks);
    extras.push_back(r.condition.extras);
  }
  LatentRecord out;
  out.z_base = torch::stack(base);
  out.z_truth = torch::stack(truth);
  out.condition = {torch::cat(latents), torch::cat(masks), torch::cat(extras)};
  return out;
}

// The condition as the weights' mode reads it: the meta planes only for "meta".
ConditionSlots ConditionFor(const TcmConfig& config, const ConditionSlots& c) {
  if (config.condition == "meta") return c;
  return {c.latents, c.masks, torch::Tensor()};
}

// The arm's loss on a batch, its draws (steps, times, noise) from `seed`.
torch::Tensor ArmLoss(TcmLayers& tcm, const LatentRecord& batch, std::uint64_t seed) {
  const TcmConfig& t = tcm->config();
  const ConditionSlots condition = ConditionFor(t, batch.condition);
  const std::int64_t n = batch.z_base.size(0);
  Rng rng(seed);
  auto generator = at::make_generator<at::CPUGeneratorImpl>(seed + 1);
  const torch::Tensor eps = torch::randn(batch.z_base.sizes(), generator, batch.z_base.options());
  if (t.process == "ddpm") {
    const torch::Tensor& x0 = t.target == "truth" ? batch.z_truth : batch.z_base;
    std::vector<std::int64_t> steps;
    std::vector<float> weights;
    std::vector<torch::Tensor> noised;
    for (std::int64_t b = 0; b < n; ++b) {
      const int k = std::min(t.timesteps - 1, static_cast<int>(rng.Uniform() * t.timesteps));
      steps.push_back(k);
      weights.push_back(t.min_snr_gamma > 0
                            ? static_cast<float>(MinSnrWeight(tcm->schedule(), k, t.min_snr_gamma))
                            : 1.0f);
      noised.push_back(AddNoise(tcm->schedule(), x0[b], eps[b], k));
    }
    const torch::Tensor eps_hat =
        tcm->denoiser()->forward(torch::stack(noised), torch::tensor(steps), condition);
    const torch::Tensor per_sample = (eps_hat - eps).pow(2).mean({1, 2, 3});
    return (per_sample * torch::tensor(weights)).mean();
  }
  std::vector<double> s;
  for (std::int64_t b = 0; b < n; ++b) {
    const double u = rng.Uniform();
    s.push_back(t.process == "regressor" || u < 0.25 ? 1.0 : 1.0 - (u - 0.25) / 0.75);
  }
  const torch::Tensor x_s = BridgeNoise(batch.z_truth, batch.z_base, eps, s, t.bridge_noise);
  std::vector<float> times(s.begin(), s.end());
  const torch::Tensor x0_hat = tcm->PredictBridgeClean(x_s, torch::tensor(times), condition);
  if (t.x0_loss == "decoded") {
    torch::Tensor target;
    {
      torch::NoGradGuard no_grad;
      target = tcm->codec()->Decode(batch.z_truth);
    }
    return (tcm->codec()->Decode(x0_hat) - target).pow(2).mean();
  }
  return (x0_hat - batch.z_truth).pow(2).mean();
}

// A crop's top-left corner in record r (h × w): centred on a cell drawn in proportion to
// |E(truth) − E(base)| with probability `oversample`, else uniform; clamped inside.
std::pair<std::int64_t, std::int64_t> CropCorner(const LatentLevel& level, std::int64_t r, int crop,
                                                 double oversample, Rng* rng) {
  const torch::Tensor& stored = level.records().stored[static_cast<std::size_t>(r)];
  const std::int64_t h = stored.size(1), w = stored.size(2), c = level.latent();
  std::int64_t cy = 0, cx = 0;
  if (rng->Uniform() < oversample) {
    // z_base and z_truth alone: the record's first 2c channels (RecordChannels).
    const torch::Tensor pair = stored.slice(0, 0, 2 * c).to(torch::kFloat32);
    const torch::Tensor d = (pair.slice(0, c) - pair.slice(0, 0, c)).abs().sum(0).flatten();
    const torch::Tensor cdf = d.cumsum(0);
    const double total = cdf[-1].item<double>();
    std::int64_t cell = static_cast<std::int64_t>(rng->Uniform() * static_cast<double>(h * w));
    if (total > 0) {
      const torch::Tensor u = torch::full({1}, rng->Uniform() * total);
      cell = std::min<std::int64_t>(torch::searchsorted(cdf, u).item<std::int64_t>(), h * w - 1);
    }
    cy = cell / w, cx = cell % w;
  } else {
    cy = static_cast<std::int64_t>(rng->Uniform() * static_cast<double>(h));
    cx = static_cast<std::int64_t>(rng->Uniform() * static_cast<double>(w));
  }
  const std::int64_t y = std::clamp<std::int64_t>(cy - crop / 2, 0, h - crop);
  const std::int64_t x = std::clamp<std::int64_t>(cx - crop / 2, 0, w - crop);
  return {y, x};
}

}  // namespace

struct LatentTrainer::State {
  std::vector<torch::Tensor> parameters, averaged;
  std::unique_ptr<torch::optim::Adam> adam;
};

LatentTrainer::LatentTrainer(Detector* detector, const TrainConfig& config,
                             std::shared_ptr<const LatentLevel> level, int crop, double oversample)
    : detector_(detector),
      config_(config),
      level_(std::move(level)),
      crop_(crop),
      oversample_(oversample),
      state_(std::make_unique<State>()) {
  config.Validate("training config");
  TcmLayers tcm = fusion::LayersOf(*detector).tcm;
  if (!tcm) throw MakeError("latent training: the weights have no TCM layers");
  const LatentRecord first = RecordOf(*level_, 0);
  if (level_->latent() != tcm->codec()->latent() || level_->slots() != tcm->config().slots) {
    throw MakeError(level_->dir(), ": records of ", level_->latent(), " latent channels and ",
                    level_->slots(), " slots; the weights have ", tcm->codec()->latent(), " and ",
                    tcm->config().slots);
  }
  if (crop < 4 || crop % 4 != 0 || crop > first.z_base.size(1) || crop > first.z_base.size(2)) {
    throw MakeError("latent training: crop ", crop,
                    " (expected a multiple of 4 up to the records' ", first.z_base.size(1), " x ",
                    first.z_base.size(2), ")");
  }
  net::PointPillarsNetImpl& net = net::Network(*detector);
  // The denoiser starts afresh, the same for the same seed: arms compared at equal compute.
  torch::manual_seed(static_cast<std::uint64_t>(config.seed));
  DenoiserNet fresh(tcm->codec()->latent(), tcm->config().slots,
                    ParseCondition(tcm->config().condition, "tcm"), tcm->config().width,
                    tcm->config().attention);
  {
    torch::NoGradGuard no_grad;
    auto from = fresh->named_parameters();
    for (auto& item : tcm->denoiser()->named_parameters()) item.value().copy_(from[item.key()]);
  }
  for (auto& item : net.named_parameters()) {
    const bool trained = item.key().rfind("tcm.denoiser.", 0) == 0;
    item.value().set_requires_grad(trained);
    if (trained) {
      state_->parameters.push_back(item.value());
      state_->averaged.push_back(item.value().detach().clone());
    }
  }
  state_->adam = std::make_unique<torch::optim::Adam>(
      state_->parameters,
      torch::optim::AdamOptions(config.learning_rate).weight_decay(config.weight_decay));
  net.eval();
}

LatentTrainer::~LatentTrainer() {
  for (torch::Tensor& p : net::Network(*detector_).parameters()) p.set_requires_grad(true);
}

std::int64_t LatentTrainer::trained_parameters() const {
  std::int64_t n = 0;
  for (const torch::Tensor& p : state_->parameters) n += p.numel();
  return n;
}

LatentStepLoss LatentTrainer::Step() {
  TcmLayers tcm = fusion::LayersOf(*detector_).tcm;
  const auto seed = static_cast<std::uint64_t>(config_.seed) * 0x9E3779B97F4A7C15ULL +
                    static_cast<std::uint64_t>(step_);
  const auto start = std::chrono::steady_clock::now();
  auto since = [&start] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  Rng rng(seed);
  std::vector<LatentRecord> crops;
  for (int b = 0; b < config_.batch_size; ++b) {
    const auto r = std::min<std::int64_t>(
        static_cast<std::int64_t>(rng.Uniform() * static_cast<double>(level_->size())),
        level_->size() - 1);
    const auto [y, x] = CropCorner(*level_, r, crop_, oversample_, &rng);
    crops.push_back(CropOf(*level_, r, y, x, crop_, crop_));
  }
  const LatentRecord batch = Stack(crops);
  LatentStepLoss out;
  out.data_seconds = since();
  out.learning_rate = ScheduledLearningRate(config_, step_);
  for (auto& group : state_->adam->param_groups()) {
    static_cast<torch::optim::AdamOptions&>(group.options()).lr(out.learning_rate);
  }
  state_->adam->zero_grad();
  tcm->denoiser()->train();
  const torch::Tensor loss = ArmLoss(tcm, batch, seed + 7);
  loss.backward();
  torch::nn::utils::clip_grad_norm_(state_->parameters, 10.0);
  state_->adam->step();
  tcm->denoiser()->eval();
  if (config_.ema_decay > 0) {
    torch::NoGradGuard no_grad;
    for (std::size_t i = 0; i < state_->parameters.size(); ++i) {
      state_->averaged[i]
          .mul_(config_.ema_decay)
          .add_(state_->parameters[i], 1 - config_.ema_decay);
    }
  }
  ++step_;
  out.loss = loss.item<double>();
  out.step_seconds = since();
  return out;
}

void LatentTrainer::SwapAveragedWeights() {
  if (config_.ema_decay <= 0) return;
  torch::NoGradGuard no_grad;
  for (std::size_t i = 0; i < state_->parameters.size(); ++i) {
    torch::Tensor live = state_->parameters[i].detach().clone();
    state_->parameters[i].copy_(state_->averaged[i]);
    state_->averaged[i].copy_(live);
  }
}

LatentValidation LatentTrainer::Validate(const LatentLevel& level, std::int64_t records) {
  TcmLayers tcm = fusion::LayersOf(*detector_).tcm;
  torch::NoGradGuard no_grad;
  tcm->denoiser()->eval();
  LatentValidation v;
  const std::int64_t n = std::min(records, level.size());
  for (std::int64_t r = 0; r < n; ++r) {
    const LatentRecord one = Stack({RecordOf(level, r)});
    v.loss += ArmLoss(tcm, one, 0x5EED0000ULL + static_cast<std::uint64_t>(r)).item<double>();
    const torch::Tensor z0 =
        tcm->SampleFrom(one.z_base, ConditionFor(tcm->config(), one.condition), kRunTimeSeed);
    v.sample_error += (z0 - one.z_truth).pow(2).mean().item<double>();
    v.base_error += (one.z_base - one.z_truth).pow(2).mean().item<double>();
  }
  if (n > 0) v.loss /= n, v.sample_error /= n, v.base_error /= n;
  return v;
}

void LatentTrainer::SaveCheckpoint(const std::string& path, const StreamRecord& stream) const {
  SaveStageCheckpoint(*detector_, path, stream, *state_->adam, step_, kLatentStage,
                      [this](torch::serialize::OutputArchive* archive) {
                        for (std::size_t i = 0; i < state_->averaged.size(); ++i) {
                          archive->write("averaged_" + std::to_string(i), state_->averaged[i]);
                        }
                      });
}

void LatentTrainer::LoadCheckpoint(const std::string& path, const StreamRecord& stream) {
  step_ =
      LoadStageCheckpoint(detector_, path, stream, state_->adam.get(), kLatentStage,
                          [this](torch::serialize::InputArchive& archive) {
                            for (std::size_t i = 0; i < state_->averaged.size(); ++i) {
                              archive.read("averaged_" + std::to_string(i), state_->averaged[i]);
                            }
                          });
}

}  // namespace codiff::pipeline::tcm
