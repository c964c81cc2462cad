#include "pipeline/detector/fusion_layers.h"

#include <vector>

namespace codiff::pipeline::detail {

namespace nn = torch::nn;
namespace F = torch::nn::functional;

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
  compress_ = register_module(
      "compress",
      nn::Sequential(nn::Conv2d(nn::Conv2dOptions(channels, hidden, 1).bias(false)),
                     nn::BatchNorm2d(nn::BatchNorm2dOptions(hidden).eps(1e-3).momentum(0.1)),
                     nn::ReLU(), nn::AvgPool2d(nn::AvgPool2dOptions(2))));
  message_ =
      register_module("message", nn::Conv2d(nn::Conv2dOptions(2 * hidden, hidden, 3).padding(1)));
  update_ = register_module("update", ConvGru(hidden, hidden));
  expand_ = register_module("expand", nn::Conv2d(nn::Conv2dOptions(hidden, channels, 1)));
  torch::NoGradGuard no_grad;
  expand_->weight.zero_();
  expand_->bias.zero_();
}

torch::Tensor V2VNetLayersImpl::forward(const torch::Tensor& maps, const torch::Tensor& masks) {
  const std::int64_t n = maps.size(0);
  // A coarse cell counts as seen when most of its four fine cells are.
  const torch::Tensor seen =
      (F::avg_pool2d(masks, F::AvgPool2dFuncOptions(2)) > 0.5).to(maps.dtype());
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
  const torch::Tensor fine =
      F::interpolate(h[0], F::InterpolateFuncOptions()
                               .size(std::vector<std::int64_t>{maps.size(2), maps.size(3)})
                               .mode(torch::kBilinear)
                               .align_corners(false));
  return maps[0] + expand_(fine)[0];
}

}  // namespace codiff::pipeline::detail
