#include "pipeline/fusion/feature_fusion.h"

#include <cmath>
#include <limits>

#include "sim/error.h"

namespace codiff::pipeline::fusion {

std::pair<torch::Tensor, torch::Tensor> Stack(const std::vector<AgentMap>& agents) {
  if (agents.empty()) throw MakeError("feature fusion: no agent (the ego comes first)");
  const torch::Tensor& ego = agents.front().features;
  std::vector<torch::Tensor> features, masks;
  for (std::size_t i = 0; i < agents.size(); ++i) {
    const AgentMap& a = agents[i];
    if (a.features.sizes() != ego.sizes() || a.features.dim() != 3 || a.mask.dim() != 3 ||
        a.mask.size(0) != 1 || a.mask.size(1) != ego.size(1) || a.mask.size(2) != ego.size(2)) {
      throw MakeError("feature fusion: agent ", i, " has features ", a.features.sizes(),
                      " and mask ", a.mask.sizes(), "; expected ", ego.sizes(), " and [1, ",
                      ego.size(1), ", ", ego.size(2), "]");
    }
    features.push_back(a.features);
    masks.push_back(i == 0 ? torch::ones_like(a.mask) : a.mask);
  }
  return {torch::stack(features), torch::stack(masks)};
}

torch::Tensor MaxFusion(const std::vector<AgentMap>& agents) {
  const auto [x, mask] = Stack(agents);
  // Cells an agent does not see cannot win the maximum; the ego sees every cell.
  const torch::Tensor lowest =
      torch::full({}, -std::numeric_limits<float>::infinity(), x.options());
  return torch::where(mask > 0.5, x, lowest).amax(0);
}

torch::Tensor AttentionFusion(const std::vector<AgentMap>& agents) {
  const auto [x, mask] = Stack(agents);
  const std::int64_t c = x.size(1);
  // Score of agent j for the ego's query at every cell: [N, ny, nx].
  torch::Tensor score = (x * x[0].unsqueeze(0)).sum(1) / std::sqrt(static_cast<double>(c));
  score = score.masked_fill(mask.squeeze(1) < 0.5, -std::numeric_limits<float>::infinity());
  const torch::Tensor weight = torch::softmax(score, 0).unsqueeze(1);  // [N, 1, ny, nx]
  return (weight * x).sum(0);
}

}  // namespace codiff::pipeline::fusion
