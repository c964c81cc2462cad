#include "pipeline/detector/network.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>

#include "sim/base/error.h"
#include "sim/base/files.h"

namespace codiff::pipeline::net {

namespace nn = torch::nn;

namespace {

// libtorch announces that scatter_reduce is "in beta" through glog on first use; the operation
// is stable for our use (amax over a fixed index), so that one notice is dropped and every other
// warning still reaches stderr.
class QuietBetaNotices : public c10::WarningHandler {
 public:
  void process(const c10::SourceLocation& where, const std::string& msg, bool verbatim) override {
    if (msg.find("is in beta") != std::string::npos) return;
    fallback_.process(where, msg, verbatim);
  }

 private:
  c10::WarningHandler fallback_;
};

void InstallWarningFilter() {
  static QuietBetaNotices handler;
  static std::once_flag once;
  std::call_once(once, [] { c10::Warning::set_warning_handler(&handler); });
}

nn::Sequential ConvBnRelu(int in, int out, int kernel, int stride, bool transpose = false) {
  nn::Sequential s;
  if (transpose) {
    s->push_back(nn::ConvTranspose2d(
        nn::ConvTranspose2dOptions(in, out, kernel).stride(stride).bias(false)));
  } else {
    s->push_back(nn::Conv2d(
        nn::Conv2dOptions(in, out, kernel).stride(stride).padding(kernel / 2).bias(false)));
  }
  s->push_back(nn::BatchNorm2d(nn::BatchNorm2dOptions(out).eps(1e-3).momentum(0.1)));
  s->push_back(nn::ReLU());
  return s;
}

}  // namespace

PillarTensors ToTensors(const std::vector<const PillarBatch*>& batches, std::int64_t cells) {
  std::int64_t points = 0, pillars = 0;
  for (const PillarBatch* b : batches) {
    pillars += b->pillars;
    for (int p = 0; p < b->pillars; ++p) points += b->counts[p];
  }
  PillarTensors t;
  t.batch = static_cast<std::int64_t>(batches.size());
  t.points = torch::empty({points, kPillarFeatures}, torch::kFloat32);
  t.point_pillar = torch::empty({points}, torch::kInt64);
  t.pillar_cell = torch::empty({pillars}, torch::kInt64);
  float* dst = t.points.data_ptr<float>();
  std::int64_t* owner = t.point_pillar.data_ptr<std::int64_t>();
  std::int64_t* cell = t.pillar_cell.data_ptr<std::int64_t>();
  std::int64_t pillar = 0;
  for (std::size_t b = 0; b < batches.size(); ++b) {
    const PillarBatch& batch = *batches[b];
    for (int p = 0; p < batch.pillars; ++p, ++pillar) {
      const float* src =
          &batch.features[static_cast<std::size_t>(p) * batch.max_points * kPillarFeatures];
      const std::size_t n = static_cast<std::size_t>(batch.counts[p]) * kPillarFeatures;
      std::copy(src, src + n, dst);
      dst += n;
      std::fill(owner, owner + batch.counts[p], pillar);
      owner += batch.counts[p];
      cell[pillar] = static_cast<std::int64_t>(b) * cells + batch.cells[p];
    }
  }
  return t;
}

PointPillarsNetImpl::PointPillarsNetImpl(const DetectorConfig& config) : config_(config) {
  InstallWarningFilter();
  const NetworkConfig& n = config.network;
  pfn_linear_ = register_module(
      "pfn_linear", nn::Linear(nn::LinearOptions(kPillarFeatures, n.pillar_channels).bias(false)));
  pfn_norm_ = register_module(
      "pfn_norm",
      nn::BatchNorm1d(nn::BatchNorm1dOptions(n.pillar_channels).eps(1e-3).momentum(0.1)));
  int in = n.pillar_channels;
  for (std::size_t i = 0; i < n.channels.size(); ++i) {
    nn::Sequential block;
    block->extend(*ConvBnRelu(in, n.channels[i], 3, 2));
    for (int l = 1; l < n.layers[i]; ++l)
      block->extend(*ConvBnRelu(n.channels[i], n.channels[i], 3, 1));
    blocks_.emplace_back(register_module("block" + std::to_string(i), block));
    const int factor = 1 << i;  // block i sits at stride 2^(i+1); the head at stride 2
    upsamples_.emplace_back(register_module(
        "up" + std::to_string(i), factor == 1 ? ConvBnRelu(n.channels[i], n.upsample_channels, 1, 1)
                                              : ConvBnRelu(n.channels[i], n.upsample_channels,
                                                           factor, factor, /*transpose=*/true)));
    in = n.channels[i];
  }
  const int head_in = n.upsample_channels * static_cast<int>(n.channels.size());
  heatmap_head_ =
      register_module("heatmap_head", nn::Conv2d(nn::Conv2dOptions(head_in, config.groups(), 1)));
  box_head_ = register_module("box_head", nn::Conv2d(nn::Conv2dOptions(head_in, kBoxCode, 1)));
  variance_head_ = register_module("variance_head", nn::Conv2d(nn::Conv2dOptions(head_in, 3, 1)));
  // Focal-loss prior: every cell starts at p ~ 0.1 (CenterPoint's -2.19), so background does not
  // swamp the first steps.
  torch::NoGradGuard no_grad;
  heatmap_head_->bias.fill_(-2.19);
  variance_head_->bias.zero_();
}

torch::Tensor PointPillarsNetImpl::Scatter(const torch::Tensor& pillar_features,
                                           const PillarTensors& input) const {
  const std::int64_t nx = config_.grid.nx(), ny = config_.grid.ny();
  const std::int64_t c = pillar_features.size(1);
  torch::Tensor canvas = torch::zeros({c, input.batch * ny * nx}, pillar_features.options());
  if (pillar_features.size(0) > 0) {
    canvas = canvas.index_copy(1, input.pillar_cell, pillar_features.t());
  }
  return canvas.view({c, input.batch, ny, nx}).permute({1, 0, 2, 3}).contiguous();
}

std::vector<torch::Tensor> PointPillarsNetImpl::Encode(const PillarTensors& input) {
  // Pillar feature net: a shared linear layer per point, max over each pillar's points.
  const std::int64_t pillars = input.pillar_cell.size(0);
  torch::Tensor x = torch::relu(pfn_norm_(pfn_linear_(input.points)));
  torch::Tensor pillar_features = torch::zeros({pillars, x.size(1)}, x.options());
  if (pillars > 0) {
    const torch::Tensor index = input.point_pillar.unsqueeze(1).expand_as(x);
    pillar_features = pillar_features.scatter_reduce(0, index, x, "amax", /*include_self=*/true);
  }
  torch::Tensor bev = Scatter(pillar_features, input);
  std::vector<torch::Tensor> scales;
  for (torch::nn::Sequential& block : blocks_) {
    bev = block->forward(bev);
    scales.push_back(bev);
  }
  return scales;
}

torch::Tensor PointPillarsNetImpl::Neck(const std::vector<torch::Tensor>& scales) {
  std::vector<torch::Tensor> ups;
  for (std::size_t i = 0; i < upsamples_.size(); ++i)
    ups.push_back(upsamples_[i]->forward(scales[i]));
  return torch::cat(ups, 1);
}

HeadOutput PointPillarsNetImpl::Heads(const torch::Tensor& features) {
  HeadOutput out;
  out.features = features;
  out.heatmap = heatmap_head_(features);
  out.box = box_head_(features);
  // The variance head reads the features detached: its loss weighs a residual by e^{-s}, up to
  // e^10 at the clamp, so once the boxes fit well a small jump of the box head's residual would
  // pull the shared features with a weight 10^4 times the detection losses' and undo them (a
  // tiny model overfitting four frames diverged so within 430 steps). It learns how wrong the
  // boxes are from the features they are read from, and leaves those features to the detection.
  out.log_var = variance_head_(features.detach()).clamp(-10.0, 10.0);
  return out;
}

void PointPillarsNetImpl::Attach(const std::string& name,
                                 std::shared_ptr<torch::nn::Module> layers) {
  layers->train(is_training());
  register_module(name, std::move(layers));
  attached_.push_back(name);
}

bool PointPillarsNetImpl::IsAttached(const std::string& key) const {
  for (const std::string& name : attached_) {
    if (key.rfind(name + ".", 0) == 0) return true;
  }
  return false;
}

HeadOutput PointPillarsNetImpl::forward(const PillarTensors& input) {
  std::vector<torch::Tensor> scales = Encode(input);
  HeadOutput out = Heads(Neck(scales));
  out.scales = std::move(scales);
  return out;
}

std::vector<torch::Tensor> BatchFusion::FuseScales(const std::vector<torch::Tensor>&,
                                                   const std::vector<DetectorSample>&,
                                                   const SenderMaps*) const {
  throw MakeError("batch fusion: this method fuses the neck's map, not every scale");
}

TargetTensors ToTensors(const std::vector<HeadTargets>& targets, const DetectorConfig& config) {
  const std::int64_t b = static_cast<std::int64_t>(targets.size());
  const std::int64_t g = config.groups(), ny = config.head_ny(), nx = config.head_nx();
  std::int64_t k = 1;
  for (const HeadTargets& t : targets) k = std::max<std::int64_t>(k, t.index.size());
  TargetTensors out{torch::empty({b, g, ny, nx}), torch::empty({b, 1, ny, nx}),
                    torch::zeros({b, k}, torch::kInt64), torch::zeros({b, k, kBoxCode}),
                    torch::zeros({b, k})};
  for (std::int64_t i = 0; i < b; ++i) {
    const HeadTargets& t = targets[static_cast<std::size_t>(i)];
    std::copy(t.heatmap.begin(), t.heatmap.end(), out.heatmap[i].data_ptr<float>());
    std::copy(t.care.begin(), t.care.end(), out.care[i].data_ptr<float>());
    std::copy(t.index.begin(), t.index.end(), out.index[i].data_ptr<std::int64_t>());
    std::copy(t.code.begin(), t.code.end(), out.code[i].data_ptr<float>());
    out.valid[i].narrow(0, 0, static_cast<std::int64_t>(t.index.size())).fill_(1.0);
  }
  return out;
}

Losses ComputeLosses(const HeadOutput& out, const TargetTensors& t, const LossConfig& config,
                     double cell) {
  using torch::indexing::Slice;
  const torch::Tensor objects = t.valid.sum().clamp_min(1.0);  // regression cells
  Losses l;

  // CenterNet's focal loss over every cared-for cell; the peaks (target exactly 1) are the
  // positives, the rest are negatives down-weighted by (1 - y)^beta near a peak.
  const torch::Tensor log_p = torch::log_sigmoid(out.heatmap);
  const torch::Tensor log_not_p = torch::log_sigmoid(-out.heatmap);
  const torch::Tensor p = torch::sigmoid(out.heatmap);
  const torch::Tensor peak = (t.heatmap >= 1.0).to(torch::kFloat32);
  const torch::Tensor positive = peak * (1 - p).pow(config.heatmap_alpha) * log_p;
  const torch::Tensor negative = (1 - peak) * (1 - t.heatmap).pow(config.heatmap_beta) *
                                 p.pow(config.heatmap_alpha) * log_not_p;
  l.heatmap = -((positive + negative) * t.care).sum() / peak.sum().clamp_min(1.0);

  // The box code and log variances at each object's centre cell: [B, C, H, W] -> [B, K, C].
  auto gather = [&t](const torch::Tensor& map) {
    const std::int64_t b = map.size(0), c = map.size(1);
    return map.reshape({b, c, -1})
        .gather(2, t.index.unsqueeze(1).expand({b, c, t.index.size(1)}))
        .permute({0, 2, 1});
  };
  const torch::Tensor pred = gather(out.box);
  const torch::Tensor valid = t.valid.unsqueeze(2);
  l.box = ((pred - t.code).abs() * valid).sum() / objects;

  // KL-style uncertainty (CoAlign): 0.5 (e^{-s} Δ² + s) on x, y (m) and the heading over the full
  // circle. The residual is detached: this head learns how wrong the box head is, not to move it.
  const torch::Tensor s = gather(out.log_var);
  const torch::Tensor d_xy = (pred.index({Slice(), Slice(), Slice(0, 2)}) -
                              t.code.index({Slice(), Slice(), Slice(0, 2)})) *
                             cell;
  const torch::Tensor yaw_pred =
      torch::atan2(pred.index({Slice(), Slice(), 6}), pred.index({Slice(), Slice(), 7}));
  const torch::Tensor yaw_goal =
      torch::atan2(t.code.index({Slice(), Slice(), 6}), t.code.index({Slice(), Slice(), 7}));
  torch::Tensor d_yaw = yaw_pred - yaw_goal;
  d_yaw = d_yaw - 2 * M_PI * torch::round(d_yaw / (2 * M_PI));
  const torch::Tensor residual = torch::cat({d_xy, d_yaw.unsqueeze(2)}, 2).detach();
  l.uncertainty = (0.5 * (torch::exp(-s) * residual.pow(2) + s) * valid).sum() / objects;
  l.total =
      l.heatmap + config.regression_weight * l.box + config.uncertainty_weight * l.uncertainty;
  return l;
}

void ReadArchiveFile(const std::string& path, const char* what,
                     torch::serialize::InputArchive* archive) {
  try {
    archive->load_from(path);
  } catch (const std::exception&) {
    // Not only c10::Error: a damaged TorchScript source fails to compile with a
    // torch::jit::ErrorReport, which is a std::exception of its own.
    throw MakeError(path, ": not a readable ", what, " (corrupt or truncated)");
  }
}

std::string ReadArchiveConfig(torch::serialize::InputArchive& archive, const std::string& path,
                              const char* what) {
  c10::IValue tag, yaml;
  if (!archive.try_read("codiff_architecture", tag) || !tag.isString()) {
    throw MakeError(path, ": ", what, " file has no architecture tag (expected '", kArchitecture,
                    "')");
  }
  if (tag.toStringRef() != kArchitecture) {
    throw MakeError(path, ": ", what, " of architecture '", tag.toStringRef(),
                    "', this codiff reads '", kArchitecture,
                    "' (retrain with codiff train detector)");
  }
  if (!archive.try_read("codiff_config", yaml) || !yaml.isString()) {
    throw MakeError(path, ": ", what, " file has no 'codiff_config'");
  }
  return yaml.toStringRef();
}

std::string StateDigest(const Detector& detector, const std::string& config_yaml) {
  std::uint64_t hash = Fnv1a(config_yaml);
  auto add = [&hash](const std::string& name, const torch::Tensor& value) {
    const torch::Tensor t = value.detach().to(torch::kCPU).contiguous();
    std::string head = name + "|" + std::string(c10::toString(t.scalar_type())) + "|";
    for (const std::int64_t size : t.sizes()) head += std::to_string(size) + ",";
    hash = Fnv1a(head, hash);
    hash = Fnv1a(std::string(static_cast<const char*>(t.data_ptr()), t.nbytes()), hash);
  };
  const PointPillarsNetImpl& network = Network(detector);
  for (const auto& item : network.named_parameters()) add(item.key(), item.value());
  for (const auto& item : network.named_buffers()) add(item.key(), item.value());
  char digest[17];
  std::snprintf(digest, sizeof(digest), "%016llx", static_cast<unsigned long long>(hash));
  return digest;
}

void CheckStateDigest(torch::serialize::InputArchive& archive, const Detector& detector,
                      const std::string& path, const char* what) {
  c10::IValue stored;
  if (!archive.try_read("codiff_digest", stored) || !stored.isString()) {
    throw MakeError(path, ": ", what, " file has no 'codiff_digest' (damaged, or written by an ",
                    "older codiff: save it again with this one)");
  }
  c10::IValue yaml;
  if (!archive.try_read("codiff_config", yaml) || !yaml.isString()) {
    throw MakeError(path, ": ", what, " file has no 'codiff_config'");
  }
  if (stored.toStringRef() != StateDigest(detector, yaml.toStringRef())) {
    throw MakeError(path, ": ", what, " file is damaged: its tensors do not match the digest ",
                    stored.toStringRef(), " stored with them");
  }
}

void LoadNetwork(torch::serialize::InputArchive& archive, Detector* detector,
                 const std::string& path, const char* what) {
  PointPillarsNetImpl& network = Network(*detector);
  const torch::OrderedDict<std::string, std::shared_ptr<torch::nn::Module>> children =
      network.named_children();
  for (const std::string& key : archive.keys()) {
    torch::serialize::InputArchive layers;
    if (children.contains(key) || !archive.try_read(key, layers)) continue;
    throw MakeError(path, ": ", what, " file holds the '", key, "' layers of the method it was ",
                    "trained for ('", detector->config().trained_for, "'), which were not loaded ",
                    "with it (read it as that method's weights)");
  }
  try {
    network.load(archive);
  } catch (const c10::Error& e) {
    throw MakeError(path, ": ", what,
                    " do not fit the architecture of their config: ", e.what_without_backtrace());
  }
}

void SaveArchive(const Detector& detector, const std::string& path,
                 const std::function<void(torch::serialize::OutputArchive*)>& extra) {
  namespace fs = std::filesystem;
  const fs::path target(path);
  if (target.has_parent_path()) fs::create_directories(target.parent_path());
  const std::string temp = path + ".partial";
  try {
    torch::serialize::OutputArchive archive;
    if (extra) {
      torch::serialize::OutputArchive model;
      Network(detector).save(model);
      archive.write("model", model);
      extra(&archive);
    } else {
      Network(detector).save(archive);
    }
    archive.write("codiff_architecture", c10::IValue(std::string(kArchitecture)));
    const std::string yaml = DetectorConfigToYaml(detector.config());
    archive.write("codiff_config", c10::IValue(yaml));
    archive.write("codiff_digest", c10::IValue(StateDigest(detector, yaml)));
    archive.save_to(temp);
  } catch (const c10::Error& e) {
    throw MakeError(path, ": cannot write: ", e.what_without_backtrace());
  }
  fs::rename(temp, target);
}

}  // namespace codiff::pipeline::net
