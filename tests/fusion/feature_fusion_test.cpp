// The parameter-free fusions against their definitions: masks exclude what an agent cannot see,
// the order of the senders does not matter, and attention is a convex combination.
#include "pipeline/fusion/feature_fusion.h"

#include <gtest/gtest.h>

#include "sim/error.h"

namespace codiff::pipeline::fusion {
namespace {

std::vector<AgentMap> RandomAgents(int n, std::uint64_t seed, std::int64_t c = 4) {
  torch::manual_seed(seed);
  std::vector<AgentMap> agents;
  for (int i = 0; i < n; ++i) {
    agents.push_back({torch::randn({c, 6, 5}), (torch::rand({1, 6, 5}) > 0.3).to(torch::kFloat)});
  }
  return agents;
}

TEST(MaxFusion, IsTheMaximumOverTheAgentsThatSeeTheCell) {
  const std::vector<AgentMap> agents = RandomAgents(3, 1);
  const torch::Tensor fused = MaxFusion(agents);
  auto f = fused.accessor<float, 3>();
  for (int c = 0; c < 4; ++c) {
    for (int y = 0; y < 6; ++y) {
      for (int x = 0; x < 5; ++x) {
        float best = agents[0].features[c][y][x].item<float>();  // the ego always counts
        for (std::size_t a = 1; a < agents.size(); ++a) {
          if (agents[a].mask[0][y][x].item<float>() > 0.5f) {
            best = std::max(best, agents[a].features[c][y][x].item<float>());
          }
        }
        EXPECT_EQ(f[c][y][x], best) << c << " " << y << " " << x;
      }
    }
  }
}

TEST(MaxFusion, ASenderSeeingNothingChangesNothing) {
  std::vector<AgentMap> agents = RandomAgents(2, 2);
  agents[1] = {torch::full({4, 6, 5}, 1e6), torch::zeros({1, 6, 5})};
  EXPECT_TRUE(torch::equal(MaxFusion(agents), agents[0].features));
  EXPECT_TRUE(torch::allclose(AttentionFusion(agents), agents[0].features));
}

TEST(AttentionFusion, OfIdenticalAgentsIsTheEgo) {
  std::vector<AgentMap> agents = RandomAgents(1, 3);
  agents.push_back({agents[0].features.clone(), torch::ones({1, 6, 5})});
  agents.push_back({agents[0].features.clone(), torch::ones({1, 6, 5})});
  EXPECT_TRUE(torch::allclose(AttentionFusion(agents), agents[0].features, 1e-5, 1e-6));
}

TEST(AttentionFusion, MatchesTheSoftmaxOfScaledDotProductsAtACell) {
  const std::vector<AgentMap> agents = RandomAgents(3, 4);
  const torch::Tensor fused = AttentionFusion(agents);
  const int y = 2, x = 3;
  std::vector<torch::Tensor> seen;
  for (std::size_t a = 0; a < agents.size(); ++a) {
    if (a == 0 || agents[a].mask[0][y][x].item<float>() > 0.5f) {
      seen.push_back(agents[a].features.index({torch::indexing::Slice(), y, x}));
    }
  }
  const torch::Tensor v = torch::stack(seen);                          // [n, C]
  const torch::Tensor w = torch::softmax(v.matmul(seen[0]) / 2.0, 0);  // sqrt(C) = 2
  const torch::Tensor expected = (w.unsqueeze(1) * v).sum(0);
  EXPECT_TRUE(torch::allclose(fused.index({torch::indexing::Slice(), y, x}), expected, 1e-5, 1e-6));
}

TEST(FeatureFusion, TheOrderOfTheSendersDoesNotMatter) {
  std::vector<AgentMap> agents = RandomAgents(4, 5);
  const torch::Tensor max = MaxFusion(agents), attention = AttentionFusion(agents);
  std::swap(agents[1], agents[3]);
  EXPECT_TRUE(torch::equal(MaxFusion(agents), max));
  EXPECT_TRUE(torch::allclose(AttentionFusion(agents), attention, 1e-5, 1e-6));
}

TEST(FeatureFusion, MismatchedShapesAndNoAgentAreErrors) {
  std::vector<AgentMap> agents = RandomAgents(2, 6);
  agents[1].features = torch::zeros({4, 5, 6});
  EXPECT_THROW(MaxFusion(agents), Error);
  EXPECT_THROW(AttentionFusion({}), Error);
}

}  // namespace
}  // namespace codiff::pipeline::fusion
