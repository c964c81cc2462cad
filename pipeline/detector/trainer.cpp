#include "pipeline/detector/trainer.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "pipeline/detector/network.h"
#include "sim/base/error.h"
#include "sim/base/random.h"
#include "sim/sumo_convert.h"

namespace codiff::pipeline {

namespace fs = std::filesystem;

void TrainConfig::Validate(const std::string& source) const {
  auto require = [&](bool ok, const char* field, const char* expectation) {
    if (!ok) throw MakeError(source, ": training field '", field, "': expected ", expectation);
  };
  require(steps >= 1, "steps", ">= 1");
  require(batch_size >= 1 && batch_size <= 64, "batch_size", "1..64");
  require(learning_rate > 0 && learning_rate < 1, "learning_rate", "(0, 1)");
  require(weight_decay >= 0, "weight_decay", ">= 0");
  require(warmup_steps >= 0, "warmup_steps", ">= 0");
  require(final_learning_rate_fraction > 0 && final_learning_rate_fraction <= 1,
          "final_learning_rate_fraction", "(0, 1]");
  require(rotation_deg >= 0 && rotation_deg <= 180, "rotation_deg", "[0, 180]");
  require(scale.size() == 2 && scale[0] > 0 && scale[0] <= scale[1], "scale",
          "[low, high] with 0 < low <= high");
  require(seed >= 0, "seed", ">= 0");
  require(ema_decay >= 0 && ema_decay < 1, "ema_decay", "[0, 1) (0: no moving average)");
}

void Augment(const TrainConfig& config, std::uint64_t seed, DetectorSample* sample) {
  Rng rng(seed);
  const bool flip = config.flip && rng.Uniform() < 0.5;
  const double angle = (2 * rng.Uniform() - 1) * config.rotation_deg * M_PI / 180.0;
  const double scale = config.scale[0] + rng.Uniform() * (config.scale[1] - config.scale[0]);
  const float c = static_cast<float>(std::cos(angle) * scale);
  const float s = static_cast<float>(std::sin(angle) * scale);
  const float sign = flip ? -1.f : 1.f;
  // p -> A p with A = k R(angle) M (M mirrors y when flipped, k scales heights too).
  Eigen::Matrix2f A;
  A << c, -s * sign, s, c * sign;
  auto turn_points = [&](std::vector<float>* px, std::vector<float>* py, std::vector<float>* pz) {
    MapPlanarPoints(A, Eigen::Vector2f::Zero(), px, py);
    for (float& z : *pz) z *= static_cast<float>(scale);
  };
  turn_points(&sample->x, &sample->y, &sample->z);
  for (TrainingBox& b : sample->boxes) {
    const double x = b.box.center.x(), y = sign * b.box.center.y();
    b.box.center = {c * x - s * y, s * x + c * y, b.box.center.z() * scale};
    b.box.size *= scale;
    b.box.yaw = sim::WrapAngle(sign * b.box.yaw + angle);
  }
  // A sender's points p_s with its pose X (p_e = R(yaw) p_s + t) take the ego's augmentation
  // A = k R(angle) M too, about their own origin: A p_e = (A X A⁻¹)(A p_s), and A X A⁻¹ turns by
  // sign · yaw (mirroring flips a turn, the ego's turn cancels) and moves by A t. A sender given in
  // the ego's own frame (CooperativeSampling::feature_frame "ego", X the identity) stays in it.
  auto move_sender = [&](std::vector<float>* px, std::vector<float>* py, std::vector<float>* pz,
                         double* x_m, double* y_m, double* yaw) {
    turn_points(px, py, pz);
    const double x = *x_m, y = sign * *y_m;
    *x_m = c * x - s * y;
    *y_m = s * x + c * y;
    *yaw = sim::WrapAngle(sign * *yaw);
  };
  for (DetectorSample::Sender& sender : sample->senders) {
    move_sender(&sender.x, &sender.y, &sender.z, &sender.x_m, &sender.y_m, &sender.yaw);
    DetectorSample::Sender::Truth& t = sender.truth;
    move_sender(&t.x, &t.y, &t.z, &t.x_m, &t.y_m, &t.yaw);
  }
}

namespace net {

TrainingBatch PrepareBatch(const DetectorConfig& c, const TrainConfig& config, std::int64_t step,
                           std::vector<DetectorSample>* batch, bool augment, bool senders) {
  std::size_t sweeps = batch->size();
  if (senders) {
    for (const DetectorSample& sample : *batch) sweeps += sample.senders.size();
  }
  std::vector<PillarBatch> pillars(sweeps);  // sized once: `pointers` point into it
  std::vector<const PillarBatch*> pointers;
  std::vector<HeadTargets> head_targets;
  Pillarizer pillarizer(c.grid);
  TrainingBatch out;
  for (std::size_t b = 0; b < batch->size(); ++b) {
    DetectorSample& sample = (*batch)[b];
    if (augment) {
      Augment(config, static_cast<std::uint64_t>(config.seed) * 1000003u + step * 64 + b, &sample);
    }
    pillarizer.Run(sample.x.data(), sample.y.data(), sample.z.data(), sample.intensity.data(),
                   sample.x.size(), &pillars[b]);
    pointers.push_back(&pillars[b]);
    head_targets.push_back(BuildTargets(c, sample.boxes));
    out.objects += head_targets.back().objects;
  }
  if (senders) {
    out.sender_rows.resize(batch->size());
    for (std::size_t b = 0; b < batch->size(); ++b) {
      for (const DetectorSample::Sender& sender : (*batch)[b].senders) {
        PillarBatch& p = pillars[pointers.size()];  // one without pillars leaves it to the next
        pillarizer.Run(sender.x.data(), sender.y.data(), sender.z.data(), sender.intensity.data(),
                       sender.x.size(), &p);
        out.sender_rows[b].push_back(p.pillars == 0 ? -1 : std::int64_t(pointers.size()));
        if (p.pillars > 0) pointers.push_back(&p);
      }
    }
  }
  out.targets = ToTensors(head_targets, c);
  out.input = ToTensors(pointers, static_cast<std::int64_t>(c.grid.nx()) * c.grid.ny());
  return out;
}

namespace {

// One "setting\tvalue" line each: settings are flag names, values hold no newline.
std::string StreamText(const StreamRecord& stream) {
  std::string text;
  for (const auto& [setting, value] : stream) text += setting + "\t" + value + "\n";
  return text;
}

StreamRecord ParseStreamText(const std::string& text) {
  StreamRecord stream;
  std::size_t at = 0;
  while (at < text.size()) {
    std::size_t end = text.find('\n', at);
    if (end == std::string::npos) end = text.size();
    const std::string line = text.substr(at, end - at);
    const std::size_t tab = line.find('\t');
    stream.emplace_back(line.substr(0, tab), tab == std::string::npos ? "" : line.substr(tab + 1));
    at = end + 1;
  }
  return stream;
}

std::string ValueOf(const StreamRecord& stream, const std::string& setting) {
  for (const auto& [s, value] : stream) {
    if (s == setting) return value;
  }
  return "(not given)";
}

}  // namespace

void WriteStreamRecord(const StreamRecord& stream, torch::serialize::OutputArchive* archive) {
  if (!stream.empty()) archive->write("training_stream", c10::IValue(StreamText(stream)));
}

void CheckStreamRecord(torch::serialize::InputArchive& archive, const StreamRecord& stream,
                       const std::string& path) {
  c10::IValue stored;
  if (!archive.try_read("training_stream", stored)) {
    if (stream.empty()) return;
    throw MakeError(path,
                    ": a checkpoint that records no training stream (written before checkpoints "
                    "recorded what they were trained on: scenarios, seeds, sampling), so resuming "
                    "it cannot be checked; drop --resume to start afresh");
  }
  const StreamRecord recorded = ParseStreamText(stored.toStringRef());
  std::vector<std::string> settings;  // the checkpoint's, then any only this run has
  for (const StreamRecord* record : {&recorded, &stream}) {
    for (const auto& [setting, value] : *record) {
      if (std::find(settings.begin(), settings.end(), setting) == settings.end()) {
        settings.push_back(setting);
      }
    }
  }
  std::string differences;
  for (const std::string& setting : settings) {
    const std::string then = ValueOf(recorded, setting), now = ValueOf(stream, setting);
    if (then == now) continue;
    differences += (differences.empty() ? "" : "; ") + std::string("checkpoint ") + setting + " " +
                   then + ", this run " + setting + " " + now;
  }
  if (differences.empty()) return;
  throw MakeError(path, ": trained on another stream than this run's (", differences,
                  "): resume with the checkpoint's settings, or drop --resume to start afresh");
}

torch::serialize::InputArchive OpenCheckpoint(Detector* detector, const std::string& path,
                                              const StreamRecord& stream) {
  if (!fs::is_regular_file(path)) throw MakeError(path, ": no such checkpoint");
  torch::serialize::InputArchive archive, model;
  ReadArchiveFile(path, "checkpoint", &archive);
  const std::string stored = ReadArchiveConfig(archive, path, "checkpoint");
  if (DetectorConfigToYaml(ParseDetectorConfig(stored, path + " (codiff_config)")) !=
      DetectorConfigToYaml(detector->config())) {
    throw MakeError(path, ": checkpoint was made with a different detector config");
  }
  CheckStreamRecord(archive, stream, path);
  archive.read("model", model);
  LoadNetwork(model, detector, path, "checkpoint");
  CheckStateDigest(archive, *detector, path, "checkpoint");
  return archive;
}

}  // namespace net

struct DetectorTrainer::Optimizer {
  torch::optim::Adam adam;
  explicit Optimizer(const std::vector<torch::Tensor>& params, const TrainConfig& c)
      : adam(params, torch::optim::AdamOptions(c.learning_rate).weight_decay(c.weight_decay)) {}
};

// The moving average of the network's floating-point tensors: every parameter and the batch
// norms' running statistics (their step counters are integers and stay the live ones).
struct DetectorTrainer::Average {
  std::vector<torch::Tensor> live, average;
  std::int64_t updates = 0;

  explicit Average(net::PointPillarsNetImpl& network) {
    torch::NoGradGuard no_grad;
    for (const torch::Tensor& p : network.parameters()) live.push_back(p);
    for (const torch::Tensor& b : network.buffers()) {
      if (b.is_floating_point()) live.push_back(b);
    }
    for (const torch::Tensor& t : live) average.push_back(t.detach().clone());
  }
  void Update(double max_decay) {
    torch::NoGradGuard no_grad;
    const double k = static_cast<double>(updates++);
    const double decay = std::min(max_decay, (1 + k) / (10 + k));
    for (std::size_t i = 0; i < live.size(); ++i) {
      average[i].mul_(decay).add_(live[i].detach(), 1 - decay);
    }
  }
  void Swap() {
    torch::NoGradGuard no_grad;
    for (std::size_t i = 0; i < live.size(); ++i) {
      const torch::Tensor held = live[i].detach().clone();
      live[i].copy_(average[i]);
      average[i].copy_(held);
    }
  }
};

DetectorTrainer::DetectorTrainer(Detector* detector, const TrainConfig& config,
                                 std::shared_ptr<const net::BatchFusion> fusion)
    : detector_(detector), config_(config), fusion_(std::move(fusion)) {
  config.Validate("training config");
  optimizer_ = std::make_unique<Optimizer>(net::Network(*detector).parameters(), config);
  if (config.ema_decay > 0) average_ = std::make_unique<Average>(net::Network(*detector));
}

void DetectorTrainer::SwapAveragedWeights() {
  if (average_) average_->Swap();
}

DetectorTrainer::~DetectorTrainer() = default;

double ScheduledLearningRate(const TrainConfig& config, std::int64_t step) {
  const double base = config.learning_rate;
  if (step < config.warmup_steps) return base * (step + 1) / config.warmup_steps;
  const double progress = static_cast<double>(step - config.warmup_steps) /
                          std::max(1, config.steps - config.warmup_steps);
  const double floor = config.final_learning_rate_fraction;
  return base * (floor + (1 - floor) * 0.5 * (1 + std::cos(M_PI * std::min(1.0, progress))));
}

namespace {

// One training-mode pass, with gradients, over the samples' sweeps and their senders' (rows B
// onwards of `prepared`, TrainingBatch::sender_rows), then each sample fused with its senders'
// maps and the heads: the senders' encoders learn from the ego's loss, as the methods' papers
// train them.
net::HeadOutput FuseEndToEnd(net::PointPillarsNetImpl& network, const net::TrainingBatch& prepared,
                             const std::vector<DetectorSample>& batch,
                             const net::BatchFusion& fusion) {
  const auto b = static_cast<std::int64_t>(batch.size());
  const std::vector<torch::Tensor> scales = network.Encode(prepared.input);
  const bool per_scale = fusion.fuses_scales();
  const std::vector<torch::Tensor> maps =
      per_scale ? scales : std::vector<torch::Tensor>{network.Neck(scales)};
  net::SenderMaps senders(batch.size());
  for (std::size_t i = 0; i < batch.size(); ++i) {
    for (const std::int64_t row : prepared.sender_rows[i]) {
      std::vector<torch::Tensor> of_sender;
      if (row >= 0) {
        for (const torch::Tensor& m : maps) of_sender.push_back(m[row]);
      }
      senders[i].push_back(std::move(of_sender));
    }
  }
  std::vector<torch::Tensor> own;
  for (const torch::Tensor& m : maps) own.push_back(m.narrow(0, 0, b));
  if (per_scale) return network.Heads(network.Neck(fusion.FuseScales(own, batch, &senders)));
  return network.Heads(fusion.Fuse(own[0], batch, &senders));
}

// The senders encoded by the fusion itself, frozen, as at run time; with `heads_only`, the
// samples' encoder runs in eval mode without gradients too, so only the heads learn.
net::HeadOutput FuseFrozen(net::PointPillarsNetImpl& network, const net::PillarTensors& input,
                           const std::vector<DetectorSample>& batch, const net::BatchFusion& fusion,
                           bool heads_only) {
  if (fusion.fuses_scales()) {
    // A parameter-free fusion of every scale: while the heads learn alone, nothing before them
    // records gradients.
    if (!heads_only) {
      return network.Heads(network.Neck(fusion.FuseScales(network.Encode(input), batch, nullptr)));
    }
    torch::Tensor fused;
    {
      torch::NoGradGuard no_grad;
      network.eval();
      const std::vector<torch::Tensor> scales =
          fusion.FuseScales(network.Encode(input), batch, nullptr);
      fused = network.Neck(scales);
      network.train();
    }
    return network.Heads(fused);
  }
  if (!heads_only) {
    return network.Heads(fusion.Fuse(network.Neck(network.Encode(input)), batch, nullptr));
  }
  torch::Tensor features;
  {
    torch::NoGradGuard no_grad;
    network.eval();
    features = network.Neck(network.Encode(input));
    network.train();
  }
  return network.Heads(fusion.Fuse(features, batch, nullptr));
}

}  // namespace

StepLosses DetectorTrainer::Step(std::vector<DetectorSample> batch, bool augment) {
  net::PointPillarsNetImpl& network = net::Network(*detector_);
  const DetectorConfig& c = detector_->config();
  const bool heads_only = fusion_ && step_ < heads_only_until_;
  const bool joint = fusion_ && senders_end_to_end_ && !heads_only;
  const net::TrainingBatch prepared =
      net::PrepareBatch(c, config_, step_, &batch, augment, /*senders=*/joint);
  const net::TargetTensors& targets = prepared.targets;
  const net::PillarTensors& input = prepared.input;
  network.train();
  StepLosses out;
  out.learning_rate = ScheduledLearningRate(config_, step_);
  for (auto& group : optimizer_->adam.param_groups()) {
    static_cast<torch::optim::AdamOptions&>(group.options()).lr(out.learning_rate);
  }
  optimizer_->adam.zero_grad();
  net::HeadOutput head;
  if (!fusion_) {
    head = network.forward(input);
  } else if (joint) {
    head = FuseEndToEnd(network, prepared, batch, *fusion_);
  } else {
    head = FuseFrozen(network, input, batch, *fusion_, heads_only);
  }
  const net::Losses l = net::ComputeLosses(head, targets, c.loss, c.head_cell());
  l.total.backward();
  torch::nn::utils::clip_grad_norm_(network.parameters(), 10.0);
  optimizer_->adam.step();
  if (average_) average_->Update(config_.ema_decay);
  network.eval();
  ++step_;
  out.total = l.total.item<double>();
  out.heatmap = l.heatmap.item<double>();
  out.box = l.box.item<double>();
  out.uncertainty = l.uncertainty.item<double>();
  out.objects = prepared.objects;
  return out;
}

void DetectorTrainer::SaveCheckpoint(const std::string& path, const StreamRecord& stream) const {
  net::SaveArchive(*detector_, path, [this, &stream](torch::serialize::OutputArchive* archive) {
    net::WriteStreamRecord(stream, archive);
    torch::serialize::OutputArchive optimizer;
    optimizer_->adam.save(optimizer);
    archive->write("optimizer", optimizer);
    archive->write("step", c10::IValue(static_cast<std::int64_t>(step_)));
    if (average_) {
      torch::serialize::OutputArchive average;
      for (std::size_t i = 0; i < average_->average.size(); ++i) {
        average.write(std::to_string(i), average_->average[i]);
      }
      average.write("updates", c10::IValue(average_->updates));
      archive->write("average", average);
    }
  });
}

void DetectorTrainer::LoadCheckpoint(const std::string& path, const StreamRecord& stream) {
  try {
    torch::serialize::InputArchive archive = net::OpenCheckpoint(detector_, path, stream);
    torch::serialize::InputArchive optimizer;
    c10::IValue step;
    archive.read("optimizer", optimizer);
    archive.read("step", step);
    optimizer_->adam.load(optimizer);
    step_ = step.toInt();
    // A checkpoint of a run without the average starts one from its weights.
    torch::serialize::InputArchive average;
    if (average_) average_ = std::make_unique<Average>(net::Network(*detector_));
    if (average_ && archive.try_read("average", average)) {
      for (std::size_t i = 0; i < average_->average.size(); ++i) {
        torch::Tensor stored;
        average.read(std::to_string(i), stored);
        if (!stored.sizes().equals(average_->average[i].sizes())) {
          throw MakeError(path, ": its moving average does not fit the network (tensor ", i, ")");
        }
        average_->average[i].copy_(stored);
      }
      c10::IValue updates;
      average.read("updates", updates);
      average_->updates = updates.toInt();
    }
  } catch (const c10::Error& e) {
    throw MakeError(path, ": not a readable checkpoint: ", e.what_without_backtrace());
  }
  net::Network(*detector_).eval();
}

}  // namespace codiff::pipeline
