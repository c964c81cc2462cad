#pragma once
// What a FeatureMap holds (torch): internal to the fusion module and its tests.

#include <torch/torch.h>

#include "pipeline/fusion/intermediate.h"

namespace codiff::pipeline::fusion {

struct FeatureMap::Impl {
  torch::Tensor features;             ///< [C, head_ny, head_nx], no gradient
  std::vector<torch::Tensor> scales;  ///< Encode()'s maps [C_i, ny_i, nx_i], block by block
  /// Bits the map took on the channel when it came as something smaller than `features` (a
  /// latent: LatentMessage); 0: the tensor itself, float32.
  std::int64_t sent_bits = 0;
};

}  // namespace codiff::pipeline::fusion
