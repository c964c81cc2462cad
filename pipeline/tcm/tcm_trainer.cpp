#include "pipeline/tcm/tcm_trainer.h"

#include <filesystem>

#include "pipeline/detector/network.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/tcm/latent_records.h"
#include "pipeline/tcm/stage_checkpoint.h"
#include "pipeline/tcm/tcm_layers.h"
#include "sim/base/error.h"
#include "sim/base/random.h"

namespace codiff::pipeline::tcm {

namespace fs = std::filesystem;

TcmStage ParseTcmStage(const std::string& name, const std::string& who) {
  if (name == "ae") return TcmStage::kAutoencoder;
  if (name == "diffusion") return TcmStage::kDiffusion;
  if (name == "finetune") return TcmStage::kFinetune;
  throw MakeError(who, ": unknown stage '", name, "' (ae | diffusion | finetune)");
}

const char* TcmStageName(TcmStage stage) {
  switch (stage) {
    case TcmStage::kAutoencoder:
      return "ae";
    case TcmStage::kDiffusion:
      return "diffusion";
    case TcmStage::kFinetune:
      return "finetune";
  }
  return "?";
}

const std::vector<std::string>& TcmStageNames() {
  static const std::vector<std::string> kNames{"ae", "diffusion", "finetune"};
  return kNames;
}

namespace {

// The parameters a stage trains, by name in the detector's network.
bool TrainedBy(TcmStage stage, const std::string& key) {
  switch (stage) {
    case TcmStage::kAutoencoder:
      return key.rfind("tcm.codec.", 0) == 0;
    case TcmStage::kDiffusion:
      return key.rfind("tcm.denoiser.", 0) == 0;
    case TcmStage::kFinetune:
      return key.rfind("heatmap_head.", 0) == 0 || key.rfind("box_head.", 0) == 0 ||
             key.rfind("variance_head.", 0) == 0;
  }
  return false;
}

// One sample's agents in its frame: maps [N, C, H, W], masks [N, 1, H, W], the ego first, and
// their base fusion [C, H, W].
struct SampleFusion {
  std::vector<torch::Tensor> maps, masks;  ///< per agent, the ego first (TcmLayers::Fuse)
  AgentMeta meta;                          ///< what the "meta" condition reads of them
  torch::Tensor base;
};

SampleFusion Place(const Detector& detector, const torch::Tensor& own, const DetectorSample& sample,
                   bool truth) {
  const PlacedAgents placed = PlaceForTcm(detector, own, sample, truth);
  SampleFusion out;
  for (const fusion::AgentMap& a : placed.agents) {
    out.maps.push_back(a.features), out.masks.push_back(a.mask);
  }
  out.meta = fusion::MetaOf(placed.agents);
  out.base = placed.base;
  return out;
}

}  // namespace

struct TcmTrainer::State {
  std::vector<torch::Tensor> parameters;
  std::unique_ptr<torch::optim::Adam> adam;
};

TcmTrainer::TcmTrainer(Detector* detector, const TrainConfig& config, TcmStage stage)
    : detector_(detector), config_(config), stage_(stage), state_(std::make_unique<State>()) {
  config.Validate("training config");
  net::PointPillarsNetImpl& net = net::Network(*detector);
  if (!fusion::LayersOf(*detector).tcm) {
    throw MakeError("tcm training: the weights have no TCM layers (trained_for: ",
                    detector->config().trained_for, ", expected codiff)");
  }
  if (stage == TcmStage::kDiffusion && detector->config().tcm.process != "ddpm") {
    throw MakeError("tcm training: process '", detector->config().tcm.process,
                    "' trains on a latent level (--latents), not on live samples");
  }
  for (auto& item : net.named_parameters()) {
    const bool trained = TrainedBy(stage, item.key());
    item.value().set_requires_grad(trained);
    if (trained) state_->parameters.push_back(item.value());
  }
  state_->adam = std::make_unique<torch::optim::Adam>(
      state_->parameters,
      torch::optim::AdamOptions(config.learning_rate).weight_decay(config.weight_decay));
}

TcmTrainer::~TcmTrainer() {
  // Gradients are recorded again for every parameter, as a fresh network has them.
  for (torch::Tensor& p : net::Network(*detector_).parameters()) p.set_requires_grad(true);
}

std::int64_t TcmTrainer::trained_parameters() const {
  std::int64_t n = 0;
  for (const torch::Tensor& p : state_->parameters) n += p.numel();
  return n;
}

namespace {

// What every stage's loss reads: the step's batch as the network takes it, each sample's agents
// and base fusion, the ego's maps [B, C, H, W] and the base fusions stacked [B, C, H, W].
struct StepInputs {
  const net::TrainingBatch& prepared;
  const std::vector<DetectorSample>& batch;
  std::vector<SampleFusion> samples;
  torch::Tensor own, base;
};

// A stage's loss, the detection loss within it, and the stage's own part (L_cmp or L_LDM).
struct StageLoss {
  torch::Tensor total;
  net::Losses detection;
  double own_part = 0;
};

// The frozen encoder and neck over the batch (in eval mode, no gradients), and each sample's
// agents placed in its frame with their base fusion.
StepInputs PlaceBatch(const Detector& detector, net::PointPillarsNetImpl& net,
                      const net::TrainingBatch& prepared,
                      const std::vector<DetectorSample>& batch) {
  StepInputs in{prepared, batch, {}, {}, {}};
  net.eval();
  {
    torch::NoGradGuard no_grad;
    in.own = net.Neck(net.Encode(prepared.input));
    for (std::size_t b = 0; b < batch.size(); ++b) {
      in.samples.push_back(Place(detector, in.own[static_cast<std::int64_t>(b)], batch[b], false));
    }
  }
  std::vector<torch::Tensor> bases;
  for (const SampleFusion& s : in.samples) bases.push_back(s.base);
  in.base = torch::stack(bases);
  return in;
}

// Stage ae: the codec's reconstruction of the base fusions and the ego's maps, and the heads'
// loss on the reconstructed bases.
StageLoss AutoencoderLoss(net::PointPillarsNetImpl& net, TcmLayers& tcm, const DetectorConfig& c,
                          const StepInputs& in) {
  tcm->codec()->train();
  const torch::Tensor inputs = torch::cat({in.base, in.own});
  const torch::Tensor reconstructed = tcm->codec()->Decode(tcm->codec()->Encode(inputs));
  const torch::Tensor compression = CompressionLoss(inputs, reconstructed);
  StageLoss loss;
  loss.detection = net::ComputeLosses(net.Heads(reconstructed.slice(0, 0, in.base.size(0))),
                                      in.prepared.targets, c.loss, c.head_cell());
  loss.total = compression + c.tcm.detection_weight * loss.detection.total;
  loss.own_part = compression.item<double>();
  return loss;
}

// Stage diffusion's clean latents (no gradients): x0 of the target (the base fusions, or with
// target "truth" the truly placed agents' base fusions), the base's latent, and the agents'
// condition.
struct CleanLatents {
  torch::Tensor x0, z_base;
  ConditionSlots condition;
};

CleanLatents EncodeTargets(const Detector& detector, TcmLayers& tcm, const DetectorConfig& c,
                           const StepInputs& in) {
  CleanLatents clean;
  std::vector<torch::Tensor> latents, masks, extras;
  {
    torch::NoGradGuard no_grad;
    torch::Tensor target = in.base;
    if (c.tcm.target == "truth") {
      std::vector<torch::Tensor> truths;
      for (std::size_t b = 0; b < in.batch.size(); ++b) {
        truths.push_back(
            Place(detector, in.own[static_cast<std::int64_t>(b)], in.batch[b], true).base);
      }
      target = torch::stack(truths);
    }
    clean.x0 = tcm->codec()->Encode(target);
    clean.z_base = c.tcm.target == "fused" ? clean.x0 : tcm->codec()->Encode(in.base);
    for (const SampleFusion& s : in.samples) {
      const ConditionSlots slots = tcm->MakeCondition(s.maps, s.masks, {}, &s.meta);
      latents.push_back(slots.latents), masks.push_back(slots.masks);
      if (slots.extras.defined()) extras.push_back(slots.extras);
    }
  }
  clean.condition = ConditionSlots{torch::cat(latents), torch::cat(masks),
                                   extras.empty() ? torch::Tensor() : torch::cat(extras)};
  return clean;
}

// Each sample's diffusion step, and the signal and noise scales √ᾱ_t and √(1 − ᾱ_t) of it, drawn
// from the training step's own seed; noised_from "base" takes the step a run with k = 1 takes,
// from where it starts (TcmConfig).
struct NoiseSteps {
  std::vector<std::int64_t> steps;
  std::vector<float> signal, noise_scale;
};

NoiseSteps DrawSteps(const NoiseSchedule& schedule, const TcmConfig& t, std::size_t samples,
                     std::uint64_t seed, std::int64_t step) {
  Rng rng(seed * 0x9E3779B97F4A7C15ULL + static_cast<std::uint64_t>(step));
  const bool from_base = t.noised_from == "base";
  NoiseSteps out;
  for (std::size_t b = 0; b < samples; ++b) {
    const int drawn = std::min(t.start_step, static_cast<int>(rng.Uniform() * (t.start_step + 1)));
    const int k = from_base ? t.start_step : drawn;
    out.steps.push_back(k);
    out.signal.push_back(static_cast<float>(std::sqrt(schedule.alpha_bar(k))));
    out.noise_scale.push_back(static_cast<float>(std::sqrt(1.0 - schedule.alpha_bar(k))));
  }
  return out;
}

// Stage diffusion: the denoiser's error on the noised latents (L_LDM), and the heads' loss on
// the decoding of its clean estimate.
StageLoss DiffusionLoss(const Detector& detector, net::PointPillarsNetImpl& net, TcmLayers& tcm,
                        const TrainConfig& train, std::int64_t step, const StepInputs& in) {
  const DetectorConfig& c = detector.config();
  tcm->denoiser()->train();
  const NoiseSchedule& schedule = tcm->schedule();
  const CleanLatents clean = EncodeTargets(detector, tcm, c, in);
  const auto seed = static_cast<std::uint64_t>(train.seed);
  const NoiseSteps drawn = DrawSteps(schedule, c.tcm, in.batch.size(), seed, step);
  const bool from_base = c.tcm.noised_from == "base";
  auto generator =
      at::make_generator<at::CPUGeneratorImpl>(seed * 31 + static_cast<std::uint64_t>(step));
  const torch::Tensor eps = torch::randn(clean.x0.sizes(), generator, clean.x0.options());
  const torch::Tensor a = torch::tensor(drawn.signal).view({-1, 1, 1, 1});
  const torch::Tensor s = torch::tensor(drawn.noise_scale).view({-1, 1, 1, 1});
  // The ε whose clean estimate below is x0: ε itself when z_t was noised from x0.
  const NoisedLatents noised =
      NoiseForTraining(schedule, clean.x0, from_base ? clean.z_base : torch::Tensor(), eps,
                       std::vector<int>(drawn.steps.begin(), drawn.steps.end()));
  const torch::Tensor& z_t = noised.z_t;
  const torch::Tensor eps_hat =
      tcm->denoiser()->forward(z_t, torch::tensor(drawn.steps), clean.condition);
  const torch::Tensor diffusion = (eps_hat - noised.target_noise).pow(2).mean();
  const torch::Tensor x0_hat = (z_t - s * eps_hat) / a;
  StageLoss loss;
  loss.detection = net::ComputeLosses(net.Heads(tcm->Decode(x0_hat, in.base, clean.z_base)),
                                      in.prepared.targets, c.loss, c.head_cell());
  loss.total = diffusion + c.tcm.detection_weight * loss.detection.total;
  loss.own_part = diffusion.item<double>();
  return loss;
}

// Stage finetune: the heads' loss on the TCM's fusion as a run samples it (no gradients through
// the TCM).
StageLoss FinetuneLoss(net::PointPillarsNetImpl& net, TcmLayers& tcm, const DetectorConfig& c,
                       const StepInputs& in) {
  std::vector<torch::Tensor> fused;
  {
    torch::NoGradGuard no_grad;
    for (const SampleFusion& s : in.samples) {
      fused.push_back(tcm->Fuse(s.base, s.maps, s.masks, kRunTimeSeed, {}, {}, &s.meta));
    }
  }
  StageLoss loss;
  loss.detection = net::ComputeLosses(net.Heads(torch::stack(fused)), in.prepared.targets, c.loss,
                                      c.head_cell());
  loss.total = loss.detection.total;
  return loss;
}

}  // namespace

TcmStepLosses TcmTrainer::Step(std::vector<DetectorSample> batch, bool augment) {
  net::PointPillarsNetImpl& net = net::Network(*detector_);
  const DetectorConfig& c = detector_->config();
  TcmLayers tcm = fusion::LayersOf(*detector_).tcm;
  const net::TrainingBatch prepared = net::PrepareBatch(c, config_, step_, &batch, augment);
  TcmStepLosses out;
  out.objects = prepared.objects;
  out.learning_rate = ScheduledLearningRate(config_, step_);
  for (auto& group : state_->adam->param_groups()) {
    static_cast<torch::optim::AdamOptions&>(group.options()).lr(out.learning_rate);
  }
  state_->adam->zero_grad();
  // The frozen parts run in eval mode; the stage's part trains.
  const StepInputs in = PlaceBatch(*detector_, net, prepared, batch);
  StageLoss loss;
  if (stage_ == TcmStage::kAutoencoder) {
    loss = AutoencoderLoss(net, tcm, c, in);
    out.compression = loss.own_part;
  } else if (stage_ == TcmStage::kDiffusion) {
    loss = DiffusionLoss(*detector_, net, tcm, config_, step_, in);
    out.diffusion = loss.own_part;
  } else {
    loss = FinetuneLoss(net, tcm, c, in);
  }
  loss.total.backward();
  torch::nn::utils::clip_grad_norm_(state_->parameters, 10.0);
  state_->adam->step();
  net.eval();
  ++step_;
  out.total = loss.total.item<double>();
  out.heatmap = loss.detection.heatmap.item<double>();
  out.box = loss.detection.box.item<double>();
  return out;
}

void TcmTrainer::SaveCheckpoint(const std::string& path, const StreamRecord& stream) const {
  SaveStageCheckpoint(*detector_, path, stream, *state_->adam, step_, TcmStageName(stage_));
}

void TcmTrainer::LoadCheckpoint(const std::string& path, const StreamRecord& stream) {
  step_ = LoadStageCheckpoint(detector_, path, stream, state_->adam.get(), TcmStageName(stage_));
}

}  // namespace codiff::pipeline::tcm
