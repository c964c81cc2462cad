#pragma once
// The learnt layers of the feature-fusion methods that have any (V2VNet's, V2X-ViT's, the TCM's).
// A method's weights file holds the detector's encoder and heads and these layers: they are
// attached to the detector's network by name before the file is read (AttachMethodLayers), so
// that one file loads, saves and is digested whole and the trainer's optimiser sees every layer,
// while the detector itself knows nothing of fusion. Speaks torch: for pipeline/fusion, the TCM's
// trainer and the benches.
//
// V2VNet (Wang et al., "V2VNet: Vehicle-to-Vehicle Communication for Joint Perception and
// Prediction"), sized for a CPU: every agent's map, already warped into the ego's frame, is
// compressed to `hidden` channels at twice the head's stride (1×1 conv, BN, ReLU, 2×2 average
// pool); then `rounds` rounds of message passing, in which agent i's message from agent j is a
// 3×3 conv over [h_i, h_j], the messages are averaged over the agents that see the cell, and a
// convolutional GRU updates h_i where agent i sees (the last round updates only the ego: nobody
// reads the others' states after it). The ego's final state, upsampled back to the head's grid by
// a 1×1 conv started at zero, is added to the ego's own map, so the untrained layers leave the
// single-agent detector unchanged.
//
//   V2VNetLayers v2v(192, 32, 2);
//   torch::Tensor fused = v2v->forward(maps, masks);   // [N, C, ny, nx], [N, 1, ny, nx], ego 0
//
// V2X-ViT (Xu et al., "V2X-ViT: Vehicle-to-Everything Cooperative Perception with Vision
// Transformer"), sized for a CPU: each agent's map pooled to twice the head's stride and
// compressed to `width` channels (2×2 average pool, 1×1 conv, BN, ReLU); each agent's tokens
// get its delay-aware positional encoding (a linear layer over a sinusoid of its message's age);
// then `layers` blocks of
//   heterogeneous multi-agent self-attention (per cell, across the agents that see it; query, key
//     and value projections by agent type — vehicle or roadside unit — and the attention and
//     message matrices by the type of the edge, i -> j), then
//   multi-scale window attention (per agent, over its own map: the heads split into branches,
//     each attending within square windows of its size, with a learnt relative-position bias;
//     the branches' outputs concatenated and projected — a plain concatenation where the paper
//     weighs them by split attention), then
//   a feed-forward layer,
// each pre-normed (LayerNorm over channels) and residual. The last block updates only the ego.
// Its final tokens come back to the head's grid and are added by a 1×1 conv started at zero,
// as V2VNet's.
//
//   V2XViTLayers vit(192, 64, 2, 4, std::vector<int>{4, 12});
//   torch::Tensor fused = vit->forward(maps, masks, {false, true}, {0.0, 0.1});

#include <torch/torch.h>

#include <string>
#include <vector>

#include "pipeline/detector/detector.h"
#include "pipeline/tcm/tcm_layers.h"

namespace codiff::pipeline::fusion {

/// A convolutional GRU cell (3×3 kernels): h' = (1 − z) h + z tanh(W [x, r h]).
class ConvGruImpl : public torch::nn::Module {
 public:
  ConvGruImpl(int input, int hidden);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& h);

 private:
  torch::nn::Conv2d gates_{nullptr}, candidate_{nullptr};
};
TORCH_MODULE(ConvGru);

class V2VNetLayersImpl : public torch::nn::Module {
 public:
  /// `channels`: the feature map's (the head's input); `hidden`: the message width.
  V2VNetLayersImpl(int channels, int hidden, int rounds);
  /// `maps` [N, C, ny, nx] in the ego's frame, the ego first; `masks` [N, 1, ny, nx] (1 where the
  /// agent sees the cell). Returns the ego's fused map [C, ny, nx]. ny and nx must be even.
  torch::Tensor forward(const torch::Tensor& maps, const torch::Tensor& masks);

 private:
  int rounds_;
  torch::nn::Sequential compress_{nullptr};
  torch::nn::Conv2d message_{nullptr};
  ConvGru update_{nullptr};
  torch::nn::Conv2d expand_{nullptr};
};
TORCH_MODULE(V2VNetLayers);

/// Heterogeneous multi-agent self-attention: one block's attention across agents, per cell.
class HeteroAttentionImpl : public torch::nn::Module {
 public:
  HeteroAttentionImpl(int width, int heads);
  /// `tokens` [N, H, W, D] (normed), `seen` [N, H, W] (float, 1 where seen), `types` 0 vehicle
  /// / 1 roadside per agent. Returns the updates [H, W, D] of agents 0..updated-1 (to be added to
  /// their tokens).
  std::vector<torch::Tensor> forward(const torch::Tensor& tokens, const torch::Tensor& seen,
                                     const std::vector<int>& types, std::int64_t updated);

 private:
  int heads_;
  std::vector<torch::nn::Linear> query_, key_, value_, out_;  ///< by agent type
  torch::Tensor attention_, message_;  ///< [4 edge types, heads, d, d], edge = 2 type_i + type_j
};
TORCH_MODULE(HeteroAttention);

/// Multi-scale window self-attention over one agent's map.
class WindowAttentionImpl : public torch::nn::Module {
 public:
  /// The heads are split evenly over the `windows` (cells a side); `heads` must be a multiple of
  /// their count and `width` of `heads`.
  WindowAttentionImpl(int width, int heads, std::vector<int> windows);
  /// `tokens` [H, W, D] (normed) to the update [H, W, D]. Maps whose sides are not multiples of
  /// a window are padded for that branch; padded cells are no keys.
  torch::Tensor forward(const torch::Tensor& tokens);

 private:
  int heads_;
  std::vector<int> windows_;
  torch::nn::Linear qkv_{nullptr}, out_{nullptr};
  std::vector<torch::Tensor> bias_;        ///< per branch [(2w − 1)², heads per branch]
  std::vector<torch::Tensor> bias_index_;  ///< per branch [w², w²] int64 into its table
};
TORCH_MODULE(WindowAttention);

/// One V2X-ViT block: agents' attention, window attention and a feed-forward layer, each
/// pre-normed and residual.
class V2XViTBlockImpl : public torch::nn::Module {
 public:
  V2XViTBlockImpl(int width, int heads, const std::vector<int>& windows);
  /// The tokens [H, W, D] of agents 0..updated-1 after the block, from every agent's `tokens`
  /// [N, H, W, D].
  std::vector<torch::Tensor> forward(const torch::Tensor& tokens, const torch::Tensor& seen,
                                     const std::vector<int>& types, std::int64_t updated);

 private:
  torch::nn::LayerNorm agents_norm_{nullptr}, window_norm_{nullptr}, ffn_norm_{nullptr};
  HeteroAttention agents_{nullptr};
  WindowAttention window_{nullptr};
  torch::nn::Sequential ffn_{nullptr};
};
TORCH_MODULE(V2XViTBlock);

class V2XViTLayersImpl : public torch::nn::Module {
 public:
  V2XViTLayersImpl(int channels, int width, int layers, int heads, std::vector<int> windows);
  /// `maps`, `masks` as V2VNet's; per agent, whether it is a roadside unit and its message's age
  /// (s; the ego's 0). Returns the ego's fused map [C, ny, nx]. ny and nx must be even.
  torch::Tensor forward(const torch::Tensor& maps, const torch::Tensor& masks,
                        const std::vector<bool>& infrastructure,
                        const std::vector<double>& delay_s);
  /// The sinusoid p(Δt) of V2X-ViT's delay-aware positional encoding, [width]: channel 2i is
  /// sin(Δt / 10000^(2i / width)), 2i + 1 its cos, with Δt in 100 ms ticks.
  torch::Tensor DelaySinusoid(double delay_s) const;

 private:
  int width_;
  torch::nn::Sequential compress_{nullptr};
  torch::nn::Linear delay_{nullptr};
  std::vector<V2XViTBlock> blocks_;
  torch::nn::Conv2d expand_{nullptr};
};
TORCH_MODULE(V2XViTLayers);

/// The names the layers are attached under (their parameters are "v2vnet.*", "v2xvit.*" and
/// "tcm.*" in a weights file).
inline constexpr const char* kV2VNetModule = "v2vnet";
inline constexpr const char* kV2XViTModule = "v2xvit";
/// The settings of the learnt fusion layers (fixed: they are part of the architecture).
inline constexpr int kV2VNetHidden = 32;
inline constexpr int kV2VNetRounds = 2;
inline constexpr int kV2XViTWidth = 64;
inline constexpr int kV2XViTLayers = 2;
inline constexpr int kV2XViTHeads = 4;
/// Window sides in cells of 2 head cells (1.6 m by default): 6.4 m and 19.2 m.
const std::vector<int>& V2XViTWindows();

/// The learnt layers a detector's weights carry for their method: at most one is set (V2VNet's
/// for weights trained for "v2vnet", V2X-ViT's for "v2xvit", the TCM's for "codiff"), all null
/// for a single-agent detector and for the methods without layers (F-Cooper, AttFuse, ...).
struct MethodLayers {
  V2VNetLayers v2vnet{nullptr};
  V2XViTLayers v2xvit{nullptr};
  tcm::TcmLayers tcm{nullptr};
};

/// The layers attached to `detector` (null where none). They run forward passes for a const
/// detector as its encoder does (torch's modules run through non-const handles); their settings
/// change only through a non-const one (SetTcmSampling).
MethodLayers LayersOf(const Detector& detector);

}  // namespace codiff::pipeline::fusion
