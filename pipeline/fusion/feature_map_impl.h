#pragma once
// What a FeatureMap holds (torch): internal to the fusion module and its tests.

#include <torch/torch.h>

#include "pipeline/fusion/intermediate.h"

namespace codiff::pipeline::fusion {

struct FeatureMap::Impl {
  torch::Tensor features;  ///< [C, head_ny, head_nx], no gradient
};

}  // namespace codiff::pipeline::fusion
