#include "pipeline/tcm/tcm_trainer.h"

#include <filesystem>

#include "pipeline/detector/network.h"
#include "pipeline/fusion/feature_fusion.h"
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
  torch::Tensor base;
};

SampleFusion Place(const Detector& detector, const torch::Tensor& own, const DetectorSample& sample,
                   bool truth) {
  const fusion::LevelAgents agents =
      fusion::SampleAgents(detector, {own}, sample, /*scales=*/false, truth);
  SampleFusion out;
  for (const fusion::AgentMap& a : agents.levels()[0]) {
    out.maps.push_back(a.features), out.masks.push_back(a.mask);
  }
  out.base = fusion::TcmBase(agents.levels()[0], fusion::LayersOf(detector).tcm->config());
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
  net.eval();
  std::vector<SampleFusion> samples;
  torch::Tensor own;
  {
    torch::NoGradGuard no_grad;
    own = net.Neck(net.Encode(prepared.input));
    for (std::size_t b = 0; b < batch.size(); ++b) {
      samples.push_back(Place(*detector_, own[static_cast<std::int64_t>(b)], batch[b], false));
    }
  }
  std::vector<torch::Tensor> bases;
  for (const SampleFusion& s : samples) bases.push_back(s.base);
  const torch::Tensor base = torch::stack(bases);
  const double lambda = c.tcm.detection_weight;
  torch::Tensor total;
  net::Losses detection;
  if (stage_ == TcmStage::kAutoencoder) {
    tcm->codec()->train();
    const torch::Tensor inputs = torch::cat({base, own});
    const torch::Tensor reconstructed = tcm->codec()->Decode(tcm->codec()->Encode(inputs));
    const torch::Tensor compression = CompressionLoss(inputs, reconstructed);
    detection = net::ComputeLosses(net.Heads(reconstructed.slice(0, 0, base.size(0))),
                                   prepared.targets, c.loss, c.head_cell());
    total = compression + lambda * detection.total;
    out.compression = compression.item<double>();
  } else if (stage_ == TcmStage::kDiffusion) {
    tcm->denoiser()->train();
    const NoiseSchedule& schedule = tcm->schedule();
    torch::Tensor x0, z_base;
    std::vector<torch::Tensor> latents, masks;
    {
      torch::NoGradGuard no_grad;
      torch::Tensor target = base;
      if (c.tcm.target == "truth") {
        std::vector<torch::Tensor> truths;
        for (std::size_t b = 0; b < batch.size(); ++b) {
          truths.push_back(
              Place(*detector_, own[static_cast<std::int64_t>(b)], batch[b], true).base);
        }
        target = torch::stack(truths);
      }
      x0 = tcm->codec()->Encode(target);
      z_base = c.tcm.target == "fused" ? x0 : tcm->codec()->Encode(base);
      for (const SampleFusion& s : samples) {
        const ConditionSlots slots = tcm->MakeCondition(s.maps, s.masks);
        latents.push_back(slots.latents), masks.push_back(slots.masks);
      }
    }
    const ConditionSlots condition{torch::cat(latents), torch::cat(masks)};
    // Steps and noise of this step's own seed.
    Rng rng(static_cast<std::uint64_t>(config_.seed) * 0x9E3779B97F4A7C15ULL +
            static_cast<std::uint64_t>(step_));
    // noised_from "base": the step a run with k = 1 takes, from where it starts (TcmConfig).
    const bool from_base = c.tcm.noised_from == "base";
    std::vector<std::int64_t> steps;
    std::vector<float> signal, noise_scale;
    for (std::size_t b = 0; b < batch.size(); ++b) {
      const int drawn =
          std::min(c.tcm.start_step, static_cast<int>(rng.Uniform() * (c.tcm.start_step + 1)));
      const int t = from_base ? c.tcm.start_step : drawn;
      steps.push_back(t);
      signal.push_back(static_cast<float>(std::sqrt(schedule.alpha_bar(t))));
      noise_scale.push_back(static_cast<float>(std::sqrt(1.0 - schedule.alpha_bar(t))));
    }
    auto generator = at::make_generator<at::CPUGeneratorImpl>(
        static_cast<std::uint64_t>(config_.seed) * 31 + static_cast<std::uint64_t>(step_));
    const torch::Tensor eps = torch::randn(x0.sizes(), generator, x0.options());
    const torch::Tensor a = torch::tensor(signal).view({-1, 1, 1, 1});
    const torch::Tensor s = torch::tensor(noise_scale).view({-1, 1, 1, 1});
    // The ε whose clean estimate below is x0: ε itself when z_t was noised from x0.
    const NoisedLatents noised =
        NoiseForTraining(schedule, x0, from_base ? z_base : torch::Tensor(), eps,
                         std::vector<int>(steps.begin(), steps.end()));
    const torch::Tensor& z_t = noised.z_t;
    const torch::Tensor& eps_target = noised.target_noise;
    const torch::Tensor eps_hat = tcm->denoiser()->forward(z_t, torch::tensor(steps), condition);
    const torch::Tensor diffusion = (eps_hat - eps_target).pow(2).mean();
    const torch::Tensor x0_hat = (z_t - s * eps_hat) / a;
    detection = net::ComputeLosses(net.Heads(tcm->Decode(x0_hat, base, z_base)), prepared.targets,
                                   c.loss, c.head_cell());
    total = diffusion + lambda * detection.total;
    out.diffusion = diffusion.item<double>();
  } else {
    std::vector<torch::Tensor> fused;
    {
      torch::NoGradGuard no_grad;
      for (const SampleFusion& s : samples) {
        fused.push_back(tcm->Fuse(s.base, s.maps, s.masks, kRunTimeSeed));
      }
    }
    detection =
        net::ComputeLosses(net.Heads(torch::stack(fused)), prepared.targets, c.loss, c.head_cell());
    total = detection.total;
  }
  total.backward();
  torch::nn::utils::clip_grad_norm_(state_->parameters, 10.0);
  state_->adam->step();
  net.eval();
  ++step_;
  out.total = total.item<double>();
  out.heatmap = detection.heatmap.item<double>();
  out.box = detection.box.item<double>();
  return out;
}

void TcmTrainer::SaveCheckpoint(const std::string& path) const {
  net::SaveArchive(*detector_, path, [this](torch::serialize::OutputArchive* archive) {
    torch::serialize::OutputArchive optimizer;
    state_->adam->save(optimizer);
    archive->write("optimizer", optimizer);
    archive->write("step", c10::IValue(static_cast<std::int64_t>(step_)));
    archive->write("tcm_stage", c10::IValue(std::string(TcmStageName(stage_))));
  });
}

void TcmTrainer::LoadCheckpoint(const std::string& path) {
  try {
    if (fs::is_regular_file(path)) {
      // The stage first: a checkpoint of another stage trains other parameters.
      torch::serialize::InputArchive peek;
      peek.load_from(path);
      c10::IValue stage;
      if (!peek.try_read("tcm_stage", stage)) {
        throw MakeError(path, ": not a checkpoint of codiff train tcm (no stage)");
      }
      if (stage.toStringRef() != TcmStageName(stage_)) {
        throw MakeError(path, ": checkpoint of stage '", stage.toStringRef(), "', resumed as '",
                        TcmStageName(stage_), "'");
      }
    }
    torch::serialize::InputArchive archive = net::OpenCheckpoint(detector_, path);
    torch::serialize::InputArchive optimizer;
    c10::IValue step;
    archive.read("optimizer", optimizer);
    archive.read("step", step);
    state_->adam->load(optimizer);
    step_ = step.toInt();
  } catch (const c10::Error& e) {
    throw MakeError(path, ": not a readable checkpoint: ", e.what_without_backtrace());
  }
  net::Network(*detector_).eval();
}

}  // namespace codiff::pipeline::tcm
