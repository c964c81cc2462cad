#include "pipeline/fusion/fusion_layers.h"

#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "pipeline/detector/network.h"
#include "pipeline/fusion/intermediate.h"
#include "sim/base/error.h"

namespace codiff::pipeline::fusion {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

namespace {

// The agent's map compressed to `hidden` channels at twice the head's stride: V2VNet pools last,
// V2X-ViT first (a quarter of the arithmetic; its 64 channels cost four times V2VNet's 32).
nn::Sequential Compression(int channels, int hidden, bool pool_first) {
  nn::Sequential s;
  if (pool_first) s->push_back(nn::AvgPool2d(nn::AvgPool2dOptions(2)));
  s->push_back(nn::Conv2d(nn::Conv2dOptions(channels, hidden, 1).bias(false)));
  s->push_back(nn::BatchNorm2d(nn::BatchNorm2dOptions(hidden).eps(1e-3).momentum(0.1)));
  s->push_back(nn::ReLU());
  if (!pool_first) s->push_back(nn::AvgPool2d(nn::AvgPool2dOptions(2)));
  return s;
}

// A coarse cell counts as seen when most of its four fine cells are: [N, 1, ny / 2, nx / 2].
torch::Tensor CoarseSeen(const torch::Tensor& masks) {
  return (F::avg_pool2d(masks, F::AvgPool2dFuncOptions(2)) > 0.5).to(masks.dtype());
}

// The ego's coarse state [1, D, H, W] back on the head's grid, through `expand`, added to its map.
torch::Tensor AddToEgo(const torch::Tensor& maps, const torch::Tensor& coarse, nn::Conv2d& expand) {
  const torch::Tensor fine =
      F::interpolate(coarse, F::InterpolateFuncOptions()
                                 .size(std::vector<std::int64_t>{maps.size(2), maps.size(3)})
                                 .mode(torch::kBilinear)
                                 .align_corners(false));
  return maps[0] + expand(fine)[0];
}

nn::Conv2d ZeroConv(int in, int out) {
  nn::Conv2d conv(nn::Conv2dOptions(in, out, 1));
  torch::NoGradGuard no_grad;
  conv->weight.zero_();
  conv->bias.zero_();
  return conv;
}

}  // namespace

ConvGruImpl::ConvGruImpl(int input, int hidden)
    : gates_(register_module(
          "gates", nn::Conv2d(nn::Conv2dOptions(input + hidden, 2 * hidden, 3).padding(1)))),
      candidate_(register_module(
          "candidate", nn::Conv2d(nn::Conv2dOptions(input + hidden, hidden, 3).padding(1)))) {}

torch::Tensor ConvGruImpl::forward(const torch::Tensor& x, const torch::Tensor& h) {
  const std::vector<torch::Tensor> zr = torch::sigmoid(gates_(torch::cat({x, h}, 1))).chunk(2, 1);
  const torch::Tensor n = torch::tanh(candidate_(torch::cat({x, zr[1] * h}, 1)));
  return (1 - zr[0]) * h + zr[0] * n;
}

V2VNetLayersImpl::V2VNetLayersImpl(int channels, int hidden, int rounds) : rounds_(rounds) {
  compress_ = register_module("compress", Compression(channels, hidden, /*pool_first=*/false));
  message_ =
      register_module("message", nn::Conv2d(nn::Conv2dOptions(2 * hidden, hidden, 3).padding(1)));
  update_ = register_module("update", ConvGru(hidden, hidden));
  expand_ = register_module("expand", ZeroConv(hidden, channels));
}

torch::Tensor V2VNetLayersImpl::forward(const torch::Tensor& maps, const torch::Tensor& masks) {
  const std::int64_t n = maps.size(0);
  const torch::Tensor seen = CoarseSeen(masks);
  std::vector<torch::Tensor> h;
  for (std::int64_t i = 0; i < n; ++i)
    h.push_back(compress_->forward(maps.narrow(0, i, 1)) * seen[i]);
  for (int round = 0; round < rounds_; ++round) {
    const std::int64_t updated = round + 1 == rounds_ ? 1 : n;  // the last round: the ego only
    std::vector<torch::Tensor> next = h;
    for (std::int64_t i = 0; i < updated; ++i) {
      torch::Tensor sum = torch::zeros_like(h[i]);
      torch::Tensor count = torch::zeros_like(seen[i]);
      for (std::int64_t j = 0; j < n; ++j) {
        if (j == i) continue;
        sum = sum + torch::relu(message_(torch::cat({h[i], h[j]}, 1))) * seen[j];
        count = count + seen[j];
      }
      const torch::Tensor mean = sum / count.clamp_min(1.0);
      next[i] = torch::where(seen[i] > 0.5, update_(mean, h[i]), h[i]);
    }
    h = std::move(next);
  }
  return AddToEgo(maps, h[0], expand_);
}

const std::vector<int>& V2XViTWindows() {
  static const std::vector<int> kWindows{4, 12};
  return kWindows;
}

HeteroAttentionImpl::HeteroAttentionImpl(int width, int heads) : heads_(heads) {
  for (int type = 0; type < 2; ++type) {
    const std::string t = std::to_string(type);
    query_.push_back(register_module("query" + t, nn::Linear(width, width)));
    key_.push_back(register_module("key" + t, nn::Linear(width, width)));
    value_.push_back(register_module("value" + t, nn::Linear(width, width)));
    out_.push_back(register_module("out" + t, nn::Linear(width, width)));
  }
  // Started as the identity: plain dot-product attention, whatever the edge.
  const int d = width / heads;
  attention_ = register_parameter("attention", torch::eye(d).repeat({4, heads, 1, 1}));
  message_ = register_parameter("message", torch::eye(d).repeat({4, heads, 1, 1}));
}

std::vector<torch::Tensor> HeteroAttentionImpl::forward(const torch::Tensor& tokens,
                                                        const torch::Tensor& seen,
                                                        const std::vector<int>& types,
                                                        std::int64_t updated) {
  const std::int64_t n = tokens.size(0), h = tokens.size(1), w = tokens.size(2);
  const std::int64_t d = tokens.size(3) / heads_;
  // [H, W, D] to [heads, H·W, d]: one batched product per head with an edge's d × d matrix.
  auto split = [&](const torch::Tensor& x) {
    return x.reshape({h * w, heads_, d}).permute({1, 0, 2}).contiguous();
  };
  std::vector<torch::Tensor> k, v;
  for (std::int64_t j = 0; j < n; ++j) {
    k.push_back(split(key_[types[j]](tokens[j])));
    v.push_back(split(value_[types[j]](tokens[j])));
  }
  const torch::Tensor keys = torch::stack(k), values = torch::stack(v);  // [N, heads, H·W, d]
  // Every sender's key and message through the matrices of its edge to a receiver of type t:
  // [N, heads, H·W, d] × [N, heads, d, d].
  std::vector<int> edges[2];
  for (int t = 0; t < 2; ++t) {
    for (std::int64_t j = 0; j < n; ++j) edges[t].push_back(2 * t + types[j]);
  }
  torch::Tensor edge_keys[2], edge_messages[2];
  for (std::int64_t i = 0; i < updated; ++i) {
    const int t = types[i];
    if (edge_keys[t].defined()) continue;
    const torch::Tensor index =
        torch::tensor(std::vector<std::int64_t>(edges[t].begin(), edges[t].end()));
    edge_keys[t] = keys.matmul(attention_.index_select(0, index));
    edge_messages[t] = values.matmul(message_.index_select(0, index));
  }
  // Agent i attends to itself wherever it is; to another agent only where that one sees.
  const torch::Tensor blind = (seen.view({n, 1, h * w}) < 0.5);
  std::vector<torch::Tensor> out;
  for (std::int64_t i = 0; i < updated; ++i) {
    const int t = types[i];
    const torch::Tensor q = split(query_[t](tokens[i])) / std::sqrt(static_cast<double>(d));
    torch::Tensor scores = (edge_keys[t] * q).sum(-1);  // [N, heads, H·W]
    torch::Tensor excluded = blind.clone();
    excluded[i].fill_(false);
    scores = scores.masked_fill(excluded, -std::numeric_limits<float>::infinity());
    const torch::Tensor weight = torch::softmax(scores, 0).unsqueeze(-1);
    const torch::Tensor sum = (edge_messages[t] * weight).sum(0);  // [heads, H·W, d]
    out.push_back(out_[t](sum.permute({1, 0, 2}).reshape({h, w, heads_ * d})));
  }
  return out;
}

WindowAttentionImpl::WindowAttentionImpl(int width, int heads, std::vector<int> windows)
    : heads_(heads), windows_(std::move(windows)) {
  if (windows_.empty() || heads % static_cast<int>(windows_.size()) != 0 || width % heads != 0) {
    throw MakeError("window attention: ", heads, " heads over ", windows_.size(),
                    " windows at width ", width, " (heads a multiple of windows, width of heads)");
  }
  qkv_ = register_module("qkv", nn::Linear(width, 3 * width));
  out_ = register_module("out", nn::Linear(width, width));
  const int per_branch = heads / static_cast<int>(windows_.size());
  for (std::size_t b = 0; b < windows_.size(); ++b) {
    const std::int64_t side = windows_[b];
    bias_.push_back(register_parameter(
        "bias" + std::to_string(b), torch::zeros({(2 * side - 1) * (2 * side - 1), per_branch})));
    // Cell a = (ya, xa) and b = (yb, xb) of a window share the table row of (ya − yb, xa − xb).
    torch::Tensor index = torch::empty({side * side, side * side}, torch::kInt64);
    auto* at = index.data_ptr<std::int64_t>();
    for (std::int64_t a = 0; a < side * side; ++a) {
      for (std::int64_t c = 0; c < side * side; ++c) {
        const std::int64_t dy = a / side - c / side + side - 1, dx = a % side - c % side + side - 1;
        at[a * side * side + c] = dy * (2 * side - 1) + dx;
      }
    }
    bias_index_.push_back(index);
  }
}

torch::Tensor WindowAttentionImpl::forward(const torch::Tensor& tokens) {
  const std::int64_t h = tokens.size(0), w = tokens.size(1), width = tokens.size(2);
  const std::int64_t d = width / heads_;
  const std::int64_t per_branch = heads_ / static_cast<std::int64_t>(windows_.size());
  const std::vector<torch::Tensor> qkv = qkv_(tokens).chunk(3, -1);  // each [H, W, D]
  std::vector<torch::Tensor> branches;
  for (std::size_t b = 0; b < windows_.size(); ++b) {
    const std::int64_t s = windows_[b];
    const std::int64_t hp = (h + s - 1) / s * s, wp = (w + s - 1) / s * s;
    const std::int64_t c0 = static_cast<std::int64_t>(b) * per_branch * d;
    // [H, W, per_branch * d] of this branch's heads, padded, to [windows, heads, s², d].
    auto windowed = [&](const torch::Tensor& x) {
      torch::Tensor part = x.narrow(-1, c0, per_branch * d);
      if (hp != h || wp != w) part = F::pad(part, F::PadFuncOptions({0, 0, 0, wp - w, 0, hp - h}));
      return part.reshape({hp / s, s, wp / s, s, per_branch, d})
          .permute({0, 2, 4, 1, 3, 5})
          .reshape({-1, per_branch, s * s, d});
    };
    const torch::Tensor q = windowed(qkv[0]), k = windowed(qkv[1]), v = windowed(qkv[2]);
    torch::Tensor bias = bias_[b].index({bias_index_[b]}).permute({2, 0, 1});  // [hb, s², s²]
    if (hp != h || wp != w) {
      // Padded cells are no keys: -inf for them, per window [windows, 1, 1, s²].
      torch::Tensor padded = torch::ones({hp, wp}, tokens.options());
      padded.narrow(0, 0, h).narrow(1, 0, w).zero_();
      padded =
          padded.reshape({hp / s, s, wp / s, s}).permute({0, 2, 1, 3}).reshape({-1, 1, 1, s * s});
      bias = bias.unsqueeze(0) +
             padded.masked_fill(padded > 0.5, -std::numeric_limits<float>::infinity());
    }
    const torch::Tensor attention = torch::softmax(
        q.matmul(k.transpose(-1, -2)) / std::sqrt(static_cast<double>(d)) + bias, -1);
    const torch::Tensor o = attention.matmul(v)
                                .reshape({hp / s, wp / s, per_branch, s, s, d})
                                .permute({0, 3, 1, 4, 2, 5})
                                .reshape({hp, wp, per_branch * d});
    branches.push_back(o.narrow(0, 0, h).narrow(1, 0, w));
  }
  return out_(torch::cat(branches, -1));
}

V2XViTBlockImpl::V2XViTBlockImpl(int width, int heads, const std::vector<int>& windows) {
  auto norm = [width] { return nn::LayerNorm(nn::LayerNormOptions({width})); };
  agents_norm_ = register_module("agents_norm", norm());
  agents_ = register_module("agents", HeteroAttention(width, heads));
  window_norm_ = register_module("window_norm", norm());
  window_ = register_module("window", WindowAttention(width, heads, windows));
  ffn_norm_ = register_module("ffn_norm", norm());
  ffn_ = register_module("ffn", nn::Sequential(nn::Linear(width, 2 * width), nn::GELU(),
                                               nn::Linear(2 * width, width)));
}

std::vector<torch::Tensor> V2XViTBlockImpl::forward(const torch::Tensor& tokens,
                                                    const torch::Tensor& seen,
                                                    const std::vector<int>& types,
                                                    std::int64_t updated) {
  std::vector<torch::Tensor> out = agents_(agents_norm_(tokens), seen, types, updated);
  for (std::int64_t i = 0; i < updated; ++i) {
    torch::Tensor x = tokens[i] + out[i];
    x = x + window_(window_norm_(x));
    x = x + ffn_->forward(ffn_norm_(x));
    out[i] = torch::where(seen[i].unsqueeze(-1) > 0.5, x, tokens[i]);
  }
  return out;
}

V2XViTLayersImpl::V2XViTLayersImpl(int channels, int width, int layers, int heads,
                                   std::vector<int> windows)
    : width_(width) {
  compress_ = register_module("compress", Compression(channels, width, /*pool_first=*/true));
  delay_ = register_module("delay", nn::Linear(width, width));
  for (int l = 0; l < layers; ++l) {
    blocks_.push_back(
        register_module("block" + std::to_string(l), V2XViTBlock(width, heads, windows)));
  }
  expand_ = register_module("expand", ZeroConv(width, channels));
}

torch::Tensor V2XViTLayersImpl::DelaySinusoid(double delay_s) const {
  const double ticks = delay_s / 0.1;
  std::vector<float> p(static_cast<std::size_t>(width_));
  for (int c = 0; c < width_; c += 2) {
    const double angle = ticks / std::pow(10000.0, static_cast<double>(c) / width_);
    p[c] = static_cast<float>(std::sin(angle));
    if (c + 1 < width_) p[c + 1] = static_cast<float>(std::cos(angle));
  }
  return torch::tensor(p);
}

torch::Tensor V2XViTLayersImpl::forward(const torch::Tensor& maps, const torch::Tensor& masks,
                                        const std::vector<bool>& infrastructure,
                                        const std::vector<double>& delay_s) {
  const std::int64_t n = maps.size(0);
  if (static_cast<std::int64_t>(infrastructure.size()) != n ||
      static_cast<std::int64_t>(delay_s.size()) != n) {
    throw MakeError("V2X-ViT: ", n, " maps, ", infrastructure.size(), " agent types and ",
                    delay_s.size(), " delays");
  }
  const torch::Tensor seen = CoarseSeen(masks).squeeze(1);  // [N, H, W]
  std::vector<int> types;
  std::vector<torch::Tensor> tokens;  // per agent [H, W, D]
  for (std::int64_t i = 0; i < n; ++i) {
    types.push_back(infrastructure[i] ? 1 : 0);
    const torch::Tensor x = compress_->forward(maps.narrow(0, i, 1))[0].permute({1, 2, 0});
    const torch::Tensor encoding = delay_(DelaySinusoid(delay_s[i]).to(maps.device()));
    tokens.push_back((x + encoding) * seen[i].unsqueeze(-1));
  }
  for (std::size_t l = 0; l < blocks_.size(); ++l) {
    const std::int64_t updated = l + 1 == blocks_.size() ? 1 : n;  // the last block: the ego only
    const std::vector<torch::Tensor> out =
        blocks_[l]->forward(torch::stack(tokens), seen, types, updated);
    for (std::int64_t i = 0; i < updated; ++i) tokens[i] = out[i];
  }
  return AddToEgo(maps, tokens[0].permute({2, 0, 1}).unsqueeze(0), expand_);
}

void AttachMethodLayers(Detector* detector) {
  const DetectorConfig& config = detector->config();
  net::PointPillarsNetImpl& network = net::Network(*detector);
  const int channels = config.head_channels();
  if (config.trained_for == kV2VNetModule) {
    network.Attach(kV2VNetModule, V2VNetLayers(channels, kV2VNetHidden, kV2VNetRounds).ptr());
  } else if (config.trained_for == kV2XViTModule) {
    network.Attach(
        kV2XViTModule,
        V2XViTLayers(channels, kV2XViTWidth, kV2XViTLayers, kV2XViTHeads, V2XViTWindows()).ptr());
  } else if (config.trained_for == tcm::kTrainedFor) {
    network.Attach(tcm::kTcmModule, tcm::TcmLayers(channels, config.tcm).ptr());
  }
}

Detector MakeMethodDetector(const DetectorConfig& config, std::uint64_t seed) {
  Detector detector(config, seed);
  AttachMethodLayers(&detector);
  return detector;
}

Detector LoadMethodWeights(const std::string& path) {
  return Detector::Load(path, AttachMethodLayers);
}

MethodLayers LayersOf(const Detector& detector) {
  MethodLayers layers;
  for (const auto& child : net::Network(detector).named_children()) {
    if (child.key() == kV2VNetModule) {
      layers.v2vnet = V2VNetLayers(std::dynamic_pointer_cast<V2VNetLayersImpl>(child.value()));
    } else if (child.key() == kV2XViTModule) {
      layers.v2xvit = V2XViTLayers(std::dynamic_pointer_cast<V2XViTLayersImpl>(child.value()));
    } else if (child.key() == tcm::kTcmModule) {
      layers.tcm = tcm::TcmLayers(std::dynamic_pointer_cast<tcm::TcmLayersImpl>(child.value()));
    }
  }
  return layers;
}

}  // namespace codiff::pipeline::fusion
