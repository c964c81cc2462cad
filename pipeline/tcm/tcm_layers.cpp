#include "pipeline/tcm/tcm_layers.h"

#include <cmath>
#include <sstream>

#include "sim/base/error.h"

namespace codiff::pipeline::tcm {

namespace nn = torch::nn;

namespace {

nn::Conv2d Conv(int in, int out, int kernel, int stride = 1) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, kernel).stride(stride).padding(kernel / 2));
}

std::string Shape(const torch::Tensor& t) {
  std::ostringstream s;
  s << t.sizes();
  return s.str();
}

// GroupNorm with 8 groups where the width allows.
nn::GroupNorm Norm(int channels) {
  const int groups = channels % 8 == 0 ? 8 : (channels % 4 == 0 ? 4 : 1);
  return nn::GroupNorm(nn::GroupNormOptions(groups, channels));
}

}  // namespace

torch::Tensor CompressionLoss(const torch::Tensor& features, const torch::Tensor& reconstructed) {
  if (features.sizes() != reconstructed.sizes()) {
    throw MakeError("compression loss: reconstruction of shape ", Shape(reconstructed),
                    ", features of ", Shape(features));
  }
  return 0.5 * (features - reconstructed).pow(2).mean();
}

LatentCodecImpl::LatentCodecImpl(int channels, int latent) : channels_(channels), latent_(latent) {
  constexpr int kHidden = 32;
  // In-place ReLUs: neither a convolution's nor a batch norm's gradient needs its output, and a
  // decoded map is the size of the feature map (a pass over it less per call).
  const nn::ReLUOptions in_place(true);
  encoder_ = register_module(
      "encoder", nn::Sequential(Conv(channels, kHidden, 1), nn::BatchNorm2d(kHidden),
                                nn::ReLU(in_place), Conv(kHidden, latent, 3),
                                nn::BatchNorm2d(nn::BatchNormOptions(latent).affine(false))));
  decoder_ =
      register_module("decoder", nn::Sequential(Conv(latent, kHidden, 3), nn::BatchNorm2d(kHidden),
                                                nn::ReLU(in_place), Conv(kHidden, channels, 1),
                                                nn::ReLU(in_place)));
}

torch::Tensor LatentCodecImpl::Encode(const torch::Tensor& features) {
  return EncodeProjected(Project(features));
}

torch::Tensor LatentCodecImpl::Project(const torch::Tensor& features) {
  if (features.dim() != 4 || features.size(1) != channels_) {
    throw MakeError("latent codec: features of shape ", Shape(features), ", expected [B, ",
                    channels_, ", H, W]");
  }
  return encoder_->begin()->forward(features);
}

torch::Tensor LatentCodecImpl::EncodeProjected(const torch::Tensor& projected) {
  const nn::Conv2dImpl& first = encoder_->begin()->get<nn::Conv2dImpl>();
  if (projected.dim() != 4 || projected.size(1) != first.options.out_channels()) {
    throw MakeError("latent codec: projected features of shape ", Shape(projected),
                    ", expected [B, ", first.options.out_channels(), ", H, W]");
  }
  torch::Tensor x = projected;
  for (auto layer = encoder_->begin() + 1; layer != encoder_->end(); ++layer) {
    x = layer->forward(x);
  }
  return x;
}

torch::Tensor LatentCodecImpl::Decode(const torch::Tensor& latent) {
  if (latent.dim() != 4 || latent.size(1) != latent_) {
    throw MakeError("latent codec: latent of shape ", Shape(latent), ", expected [B, ", latent_,
                    ", H, W] (weights of compression to ", latent_, " channels)");
  }
  return decoder_->forward(latent);
}

Condition ParseCondition(const std::string& name, const std::string& who) {
  if (name == "none") return Condition::kNone;
  if (name == "add") return Condition::kAdd;
  if (name == "concat") return Condition::kConcat;
  if (name == "meta") return Condition::kMeta;
  throw MakeError(who, ": unknown condition mode '", name, "' (none | add | concat | meta)");
}

ConditionSlots PackSlots(const torch::Tensor& latents, const torch::Tensor& masks, int slots,
                         const torch::Tensor& extras) {
  if (latents.dim() != 4 || masks.dim() != 4 || masks.size(0) != latents.size(0) ||
      masks.size(1) != 1 || masks.size(2) != latents.size(2) || masks.size(3) != latents.size(3)) {
    throw MakeError("condition slots: latents of shape ", Shape(latents), " and masks of ",
                    Shape(masks), " (expected [N, c, H, W] and [N, 1, H, W])");
  }
  const std::int64_t n = std::min<std::int64_t>(latents.size(0), slots);
  ConditionSlots out;
  out.latents = torch::zeros({1, slots, latents.size(1), latents.size(2), latents.size(3)},
                             latents.options());
  out.masks = torch::zeros({1, slots, 1, masks.size(2), masks.size(3)}, masks.options());
  using torch::indexing::Slice;
  out.latents.index_put_({0, Slice(0, n)}, latents.slice(0, 0, n) * masks.slice(0, 0, n));
  out.masks.index_put_({0, Slice(0, n)}, masks.slice(0, 0, n));
  if (extras.defined()) {
    if (extras.dim() != 4 || extras.size(0) != latents.size(0) || extras.size(1) != kMetaPlanes ||
        extras.size(2) != latents.size(2) || extras.size(3) != latents.size(3)) {
      throw MakeError("condition slots: extras of shape ", Shape(extras), " (expected [N, ",
                      kMetaPlanes, ", H, W])");
    }
    out.extras =
        torch::zeros({1, slots, kMetaPlanes, masks.size(2), masks.size(3)}, extras.options());
    out.extras.index_put_({0, Slice(0, n)}, extras.slice(0, 0, n) * masks.slice(0, 0, n));
  }
  return out;
}

torch::Tensor MetaPlanes(const AgentMeta& meta, const torch::Tensor& masks) {
  const std::int64_t n = masks.size(0);
  auto sized = [n](std::size_t size) { return size == 0 || static_cast<std::int64_t>(size) == n; };
  if (masks.dim() != 4 || masks.size(1) != 1 || !sized(meta.delay_s.size()) ||
      !sized(meta.confirmed.size()) || !sized(meta.observed.size())) {
    throw MakeError("condition meta: ", meta.delay_s.size(), " ages, ", meta.confirmed.size(),
                    " flags and ", meta.observed.size(), " observed maps for masks of shape ",
                    Shape(masks), " (expected one each per agent, or none)");
  }
  std::vector<torch::Tensor> planes;
  for (std::int64_t i = 0; i < n; ++i) {
    const auto u = static_cast<std::size_t>(i);
    const torch::Tensor& mask = masks[i];
    const double age = meta.delay_s.empty() ? 0.0 : meta.delay_s[u] / kMetaAgeScale;
    const bool confirmed = meta.confirmed.empty() || meta.confirmed[u];
    torch::Tensor observed = mask;
    if (!meta.observed.empty() && meta.observed[u].defined()) {
      if (meta.observed[u].sizes() != mask.sizes()) {
        throw MakeError("condition meta: observed cells of shape ", Shape(meta.observed[u]),
                        " for a mask of ", Shape(mask));
      }
      observed = meta.observed[u].to(mask.scalar_type());
    }
    planes.push_back(torch::cat(
        {torch::full_like(mask, age), torch::full_like(mask, confirmed ? 1.0 : 0.0), observed}));
  }
  return torch::stack(planes);
}

torch::Tensor TimestepEmbedding(const torch::Tensor& t, int dim) {
  const int half = dim / 2;
  const torch::Tensor frequencies = torch::exp(
      -std::log(10000.0) * torch::arange(half, torch::kFloat32) / static_cast<double>(half));
  const torch::Tensor angles = t.to(torch::kFloat32).unsqueeze(1) * frequencies.unsqueeze(0);
  return torch::cat({torch::sin(angles), torch::cos(angles)}, 1);
}

ResidualBlockImpl::ResidualBlockImpl(int in, int out, int embedding) {
  norm1_ = register_module("norm1", Norm(in));
  conv1_ = register_module("conv1", Conv(in, out, 3));
  time_ = register_module("time", nn::Linear(embedding, out));
  norm2_ = register_module("norm2", Norm(out));
  conv2_ = register_module("conv2", Conv(out, out, 3));
  if (in != out) skip_ = register_module("skip", Conv(in, out, 1));
}

torch::Tensor ResidualBlockImpl::forward(const torch::Tensor& x, const torch::Tensor& embedding) {
  torch::Tensor h = conv1_(torch::silu(norm1_(x)));
  h = h + time_(embedding).unsqueeze(-1).unsqueeze(-1);
  h = conv2_(torch::silu(norm2_(h)));
  return h + (skip_ ? skip_(x) : x);
}

CellAttentionImpl::CellAttentionImpl(int channels) {
  norm_ = register_module("norm", Norm(channels));
  qkv_ = register_module("qkv", Conv(channels, 3 * channels, 1));
  out_ = register_module("out", Conv(channels, channels, 1));
  torch::NoGradGuard no_grad;
  out_->weight.zero_();
  out_->bias.zero_();
}

torch::Tensor CellAttentionImpl::forward(const torch::Tensor& x) {
  const std::int64_t b = x.size(0), c = x.size(1), cells = x.size(2) * x.size(3);
  const std::vector<torch::Tensor> qkv = qkv_(norm_(x)).view({b, 3, c, cells}).unbind(1);
  const torch::Tensor weights =
      torch::softmax(torch::bmm(qkv[0].transpose(1, 2), qkv[1]) / std::sqrt(double(c)), -1);
  const torch::Tensor mixed = torch::bmm(qkv[2], weights.transpose(1, 2));  // [B, C, cells]
  return x + out_(mixed.view_as(x));
}

DenoiserNetImpl::DenoiserNetImpl(int latent, int slots, Condition condition, int width,
                                 bool attention)
    : latent_(latent), slots_(slots), width_(width), condition_(condition) {
  const int embedding = 4 * width;
  time_mlp_ = register_module("time_mlp", nn::Sequential(nn::Linear(width, embedding), nn::SiLU(),
                                                         nn::Linear(embedding, embedding)));
  const int in = condition == Condition::kConcat ? latent + slots * (latent + 1)
                 : condition == Condition::kMeta ? latent + slots * (latent + 1 + kMetaPlanes)
                                                 : latent;
  stem_ = register_module("stem", Conv(in, width, 3, 2));
  block1_ = register_module("block1", ResidualBlock(width, width, embedding));
  down_ = register_module("down", Conv(width, 2 * width, 3, 2));
  block2_ = register_module("block2", ResidualBlock(2 * width, 2 * width, embedding));
  if (attention) attention_ = register_module("attention", CellAttention(2 * width));
  up_block2_ = register_module("up_block2", ResidualBlock(4 * width, 2 * width, embedding));
  up_reduce_ = register_module("up_reduce", Conv(2 * width, width, 1));
  up_block1_ = register_module("up_block1", ResidualBlock(2 * width, width, embedding));
  out_norm_ = register_module("out_norm", Norm(width));
  out_ = register_module("out", Conv(width + in, latent, 3));
  // Started at zero: the untrained denoiser predicts no noise.
  torch::NoGradGuard no_grad;
  out_->weight.zero_();
  out_->bias.zero_();
}

torch::Tensor DenoiserNetImpl::forward(const torch::Tensor& z_t, const torch::Tensor& t,
                                       const ConditionSlots& condition) {
  if (z_t.dim() != 4 || z_t.size(1) != latent_ || t.dim() != 1 || t.size(0) != z_t.size(0)) {
    throw MakeError("denoiser: z_t of shape ", Shape(z_t), " and t of ", Shape(t),
                    ", expected [B, ", latent_, ", H, W] and [B]");
  }
  torch::Tensor x = z_t;
  if (condition_ != Condition::kNone) {
    const std::vector<std::int64_t> latents{z_t.size(0), slots_, latent_, z_t.size(2), z_t.size(3)};
    const std::vector<std::int64_t> masks{z_t.size(0), slots_, 1, z_t.size(2), z_t.size(3)};
    if (!condition.latents.defined() || condition.latents.sizes() != latents ||
        !condition.masks.defined() || condition.masks.sizes() != masks) {
      throw MakeError("denoiser: condition of shape ",
                      condition.latents.defined() ? Shape(condition.latents) : "none",
                      ", expected ", torch::IntArrayRef(latents), " with masks ",
                      torch::IntArrayRef(masks));
    }
    if (!torch::isfinite(condition.latents).all().item<bool>()) {
      throw MakeError("denoiser: condition with non-finite values");
    }
    if (condition_ == Condition::kConcat) {
      x = torch::cat({z_t, condition.latents.flatten(1, 2), condition.masks.flatten(1, 2)}, 1);
    } else if (condition_ == Condition::kMeta) {
      const std::vector<std::int64_t> extras{z_t.size(0), slots_, kMetaPlanes, z_t.size(2),
                                             z_t.size(3)};
      if (!condition.extras.defined() || condition.extras.sizes() != extras) {
        throw MakeError("denoiser: meta condition planes of shape ",
                        condition.extras.defined() ? Shape(condition.extras) : "none",
                        ", expected ", torch::IntArrayRef(extras));
      }
      x = torch::cat({z_t, condition.latents.flatten(1, 2), condition.masks.flatten(1, 2),
                      condition.extras.flatten(1, 2)},
                     1);
    } else {
      const torch::Tensor count = condition.masks.sum(1).clamp_min(1.0);
      x = z_t + (condition.latents * condition.masks).sum(1) / count;
    }
  }
  // Two halvings: pad to a multiple of 4, crop back at the end.
  const std::int64_t h = x.size(2), w = x.size(3);
  const std::int64_t ph = (4 - h % 4) % 4, pw = (4 - w % 4) % 4;
  if (ph > 0 || pw > 0) x = torch::constant_pad_nd(x, {0, pw, 0, ph});
  const torch::Tensor e = time_mlp_->forward(TimestepEmbedding(t, width_));
  const torch::Tensor s1 = block1_(stem_(x), e);  // w at 1/2
  const torch::Tensor d = down_(s1);              // 2w at 1/4
  torch::Tensor low = block2_(d, e);
  if (attention_) low = attention_(low);
  torch::Tensor u = up_block2_(torch::cat({low, d}, 1), e);
  u = up_reduce_(torch::upsample_nearest2d(u, std::vector<std::int64_t>{s1.size(2), s1.size(3)}));
  u = up_block1_(torch::cat({u, s1}, 1), e);  // w at 1/2
  u = torch::upsample_bilinear2d(torch::silu(out_norm_(u)),
                                 std::vector<std::int64_t>{x.size(2), x.size(3)},
                                 /*align_corners=*/false);
  torch::Tensor eps = out_(torch::cat({u, x}, 1));
  return eps.slice(2, 0, h).slice(3, 0, w);
}

TcmLayersImpl::TcmLayersImpl(int channels, const TcmConfig& config)
    : config_(config), schedule_(NoiseSchedule::Named(config.schedule, config.timesteps, "tcm")) {
  config.Validate("tcm layers", channels);
  const int latent = config.latent_channels(channels);
  codec_ = register_module("codec", LatentCodec(channels, latent));
  denoiser_ = register_module(
      "denoiser", DenoiserNet(latent, config.slots, ParseCondition(config.condition, "tcm"),
                              config.width, config.attention));
}

void TcmLayersImpl::SetSampling(const TcmConfig& config) {
  config.Validate("tcm sampling", codec_->channels());
  config_.schedule = config.schedule;
  config_.timesteps = config.timesteps;
  config_.start_step = config.start_step;
  config_.sampler = config.sampler;
  config_.sampling_steps = config.sampling_steps;
  config_.base = config.base;
  schedule_ = NoiseSchedule::Named(config.schedule, config.timesteps, "tcm");
}

torch::Tensor TcmLayersImpl::Decode(const torch::Tensor& z, const torch::Tensor& base,
                                    const torch::Tensor& z_base) {
  if (config_.decode == "full") return codec_->Decode(z);
  if (base.sizes() != torch::IntArrayRef({z.size(0), codec_->channels(), z.size(2), z.size(3)}) ||
      z_base.sizes() != z.sizes()) {
    throw MakeError("tcm decode: base of shape ", Shape(base), " and its latent of ", Shape(z_base),
                    " for samples of ", Shape(z), " (expected one base and its latent per sample)");
  }
  // The difference is what the sampler changed. In eval mode two decoder passes, not one over
  // both latents concatenated: libtorch's CPU convolutions take a batch of two at a little more
  // than two batches of one (fusion_bench's "TCM decode", 3-12 %). A codec in training
  // normalises by its batch's statistics: one batch of both, as one set of statistics.
  torch::Tensor change;
  if (codec_->is_training()) {
    const torch::Tensor both = codec_->Decode(torch::cat({z, z_base}));
    change = both.slice(0, 0, z.size(0)) - both.slice(0, z.size(0));
  } else {
    change = codec_->Decode(z) - codec_->Decode(z_base);
  }
  return change.add_(base);  // in place on a temporary of its own: autograd keeps both inputs
}

ConditionSlots TcmLayersImpl::MakeCondition(torch::TensorList maps, torch::TensorList masks,
                                            torch::TensorList latents, const AgentMeta* meta) {
  return MakeCondition(maps, masks, latents, meta, nullptr);
}

ConditionSlots TcmLayersImpl::MakeCondition(torch::TensorList maps, torch::TensorList masks,
                                            torch::TensorList latents, const AgentMeta* meta,
                                            std::vector<torch::Tensor>* projected) {
  if (maps.empty() || maps.size() != masks.size() ||
      (!latents.empty() && latents.size() != maps.size())) {
    throw MakeError("tcm condition: ", maps.size(), " maps, ", masks.size(), " masks and ",
                    latents.size(),
                    " latents (expected one mask per map, the ego first, and no latent or one "
                    "per map)");
  }
  // One map per encoder call: batching them would first copy them into one tensor, which costs
  // more here than the batch saves.
  std::vector<torch::Tensor> encoded;
  for (std::size_t i = 0; i < maps.size(); ++i) {
    if (maps[i].dim() != 3 || maps[i].sizes() != maps[0].sizes() || masks[i].dim() != 3 ||
        masks[i].size(0) != 1 || masks[i].size(1) != maps[0].size(1) ||
        masks[i].size(2) != maps[0].size(2)) {
      throw MakeError("tcm condition: agent ", i, " has a map of shape ", Shape(maps[i]),
                      " and a mask of ", Shape(masks[i]), "; expected ", Shape(maps[0]),
                      " and [1, H, W] as the ego's");
    }
    if (latents.empty() || !latents[i].defined()) {
      torch::Tensor p = codec_->Project(maps[i].unsqueeze(0));
      encoded.push_back(codec_->EncodeProjected(p));
      if (projected != nullptr) projected->push_back(std::move(p));
      continue;
    }
    const torch::Tensor& z = latents[i];
    if (z.dim() != 3 || z.size(0) != codec_->latent() || z.size(1) != maps[i].size(-2) ||
        z.size(2) != maps[i].size(-1)) {
      throw MakeError("tcm condition: latent ", i, " of shape ", Shape(z), ", expected [",
                      codec_->latent(), ", ", maps[i].size(-2), ", ", maps[i].size(-1), "]");
    }
    encoded.push_back(z.unsqueeze(0));
  }
  const torch::Tensor stacked = torch::stack(masks);
  const torch::Tensor extras = denoiser_->condition() == Condition::kMeta
                                   ? MetaPlanes(meta != nullptr ? *meta : AgentMeta{}, stacked)
                                   : torch::Tensor();
  return PackSlots(torch::cat(encoded), stacked, config_.slots, extras);
}

TcmLayersImpl::Sampled TcmLayersImpl::SampleLatent(const torch::Tensor& base,
                                                   torch::TensorList maps, torch::TensorList masks,
                                                   std::uint64_t seed, torch::TensorList latents,
                                                   const torch::Tensor& base_weights,
                                                   const AgentMeta* meta) {
  std::vector<torch::Tensor> projected;
  const ConditionSlots condition = MakeCondition(maps, masks, latents, meta, &projected);
  if (base_weights.defined() &&
      (base_weights.dim() != 3 || base_weights.size(0) != static_cast<std::int64_t>(maps.size()) ||
       base_weights.size(1) != base.size(-2) || base_weights.size(2) != base.size(-1))) {
    throw MakeError("tcm fuse: base weights of shape ", Shape(base_weights), " for ", maps.size(),
                    " maps of ", Shape(base), " (expected [N, H, W])");
  }
  // Non-finite weights (of non-finite maps) take the pass below, whose non-finite sample falls
  // back as any other does. Finite ones must sum to 1 per cell, which the projection path rests
  // on, and be >= 0, as AttFuse's softmax makes them.
  const bool finite_weights =
      base_weights.defined() && torch::isfinite(base_weights).all().item<bool>();
  if (finite_weights) {
    const double off = (base_weights.sum(0) - 1).abs().max().item<double>();
    if (off > 1e-3) {
      throw MakeError("tcm fuse: base weights must sum to 1 per cell (off by up to ", off, ")");
    }
    const double least = base_weights.min().item<double>();
    if (least < 0) throw MakeError("tcm fuse: base weights must be >= 0 (least ", least, ")");
  }
  torch::Tensor z_base;
  // With a latent message among the agents its map was not projected: E(base) in a pass.
  if (finite_weights && projected.size() == maps.size()) {
    // The encoder's first layer is a 1x1 convolution, affine per cell: of a weighted sum whose
    // weights sum to 1 it is the weighted sum of the agents' own, already computed above.
    torch::Tensor sum = projected[0] * base_weights[0];
    for (std::size_t j = 1; j < projected.size(); ++j) {
      sum.addcmul_(projected[j], base_weights[static_cast<std::int64_t>(j)]);
    }
    z_base = codec_->EncodeProjected(sum);
  } else {
    z_base = codec_->Encode(base.unsqueeze(0));
  }
  return {SampleFrom(z_base, condition, seed), z_base};
}

torch::Tensor TcmLayersImpl::PredictBridgeClean(const torch::Tensor& x_s, const torch::Tensor& s,
                                                const ConditionSlots& condition) {
  return x_s + denoiser_->forward(x_s, s.to(torch::kFloat32) * config_.timesteps, condition);
}

torch::Tensor TcmLayersImpl::SampleFrom(const torch::Tensor& z_base,
                                        const ConditionSlots& condition, std::uint64_t seed) {
  if (config_.process != "ddpm") {
    auto clean = [&](const torch::Tensor& x_s, double s) {
      return PredictBridgeClean(x_s, torch::full({x_s.size(0)}, s, torch::kFloat32), condition);
    };
    const int k = config_.process == "regressor" ? 1 : config_.sampling_steps;
    return SampleBridge(clean, z_base, k, config_.bridge_noise, seed + 1);
  }
  auto generator = at::make_generator<at::CPUGeneratorImpl>(seed);
  const torch::Tensor noise = torch::randn(z_base.sizes(), generator, z_base.options());
  const int t_start = config_.start_step;
  const torch::Tensor x_start = AddNoise(schedule_, z_base, noise, t_start);
  DenoiserNet denoiser = denoiser_;
  auto eps = [&](const torch::Tensor& x_t, int t) {
    return denoiser->forward(x_t, torch::full({x_t.size(0)}, t, torch::kInt64), condition);
  };
  return Sample(ParseSampler(config_.sampler, "tcm"), schedule_, eps, x_start, t_start,
                config_.sampling_steps, seed + 1);
}

torch::Tensor TcmLayersImpl::Fuse(const torch::Tensor& base, torch::TensorList maps,
                                  torch::TensorList masks, std::uint64_t seed,
                                  torch::TensorList latents, const torch::Tensor& base_weights,
                                  const AgentMeta* meta) {
  const Sampled sampled = SampleLatent(base, maps, masks, seed, latents, base_weights, meta);
  // The sample is checked, not its decoding: 1/τ of the values, and nothing decoded in vain.
  if (!torch::isfinite(sampled.z0).all().item<bool>()) {
    ++fallbacks_;
    return base;
  }
  return Decode(sampled.z0, base.unsqueeze(0), sampled.z_base)[0];
}

}  // namespace codiff::pipeline::tcm
