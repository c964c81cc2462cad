#pragma once
// Parameter-free fusion of BEV feature maps already warped into the ego's frame
// (pipeline/fusion/warp.h), per cell, across agents — the cores of two baselines of the paper's
// table:
//
//   MaxFusion        F-Cooper (Chen et al.): the element-wise maximum over the agents that see
//                    the cell.
//   AttentionFusion  AttFuse (OpenCOOD's AttFusion, Xu et al.): per cell, scaled dot-product
//                    self-attention over the agents' feature vectors, x as query, key and value,
//                    and the ego's output row kept.
//
// Agents come ego first; a cell's mask says whether the agent's grid covers it (the ego always
// does), and an agent that does not see a cell takes no part in it. Internal to the fusion
// module and its tests: it speaks torch.

#include <torch/torch.h>

#include <utility>
#include <vector>

namespace codiff::pipeline::fusion {

/// One agent's map in the ego's frame.
struct AgentMap {
  torch::Tensor features;  ///< [C, ny, nx]
  torch::Tensor mask;      ///< [1, ny, nx]: 1 where the agent sees the cell (ego: all ones)
};

/// F-Cooper: max over the agents that see each cell, [C, ny, nx]. Both fusions: @throws
/// codiff::Error if there is no agent or the shapes differ.
torch::Tensor MaxFusion(const std::vector<AgentMap>& agents);

/// AttFuse: per cell, softmax(x_ego · x_j / sqrt(C)) over the agents j that see it, then the
/// weighted sum of their x_j, [C, ny, nx].
torch::Tensor AttentionFusion(const std::vector<AgentMap>& agents);

}  // namespace codiff::pipeline::fusion
