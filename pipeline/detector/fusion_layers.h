#pragma once
// The learnt layers of the feature-fusion methods that have any, as parts of the detector's
// network (so that one weights file holds the encoder, the fusion and the heads, and the trainer's
// optimiser sees them all). Internal to pipeline/detector and pipeline/fusion: it speaks torch.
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

#include <torch/torch.h>

namespace codiff::pipeline::detail {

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

/// The name the network registers V2VNet's layers under (their parameters are "v2vnet.*").
inline constexpr const char* kV2VNetModule = "v2vnet";
/// The settings of the learnt fusion layers (fixed: they are part of the architecture).
inline constexpr int kV2VNetHidden = 32;
inline constexpr int kV2VNetRounds = 2;

}  // namespace codiff::pipeline::detail
