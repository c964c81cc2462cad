// The fusions against their definitions: masks exclude what an agent cannot see, the order of
// the senders does not matter, attention is a convex combination, and V2VNet's untrained layers
// leave the ego's map as it is.
#include "pipeline/fusion/feature_fusion.h"

#include <gtest/gtest.h>

#include "pipeline/detector/detector.h"
#include "sim/error.h"
#include "tests/detector/tiny_detector.h"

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

// V2VNet's layers with the output convolution drawn at random (trained layers are not zero).
detail::V2VNetLayers RandomV2VNet(std::int64_t channels) {
  torch::manual_seed(9);
  detail::V2VNetLayers v2v(static_cast<int>(channels), 8, 2);
  torch::NoGradGuard no_grad;
  for (auto& p : v2v->named_parameters()) {
    if (p.key().rfind("expand.", 0) == 0) p.value().normal_(0.0, 0.5);
  }
  v2v->eval();
  return v2v;
}

torch::Tensor RunV2VNet(detail::V2VNetLayers& v2v, const std::vector<AgentMap>& agents) {
  std::vector<torch::Tensor> maps, masks;
  for (const AgentMap& a : agents) maps.push_back(a.features), masks.push_back(a.mask);
  return v2v->forward(torch::stack(maps), torch::stack(masks));
}

// Even sizes (the layers pool by 2); the ego sees every cell.
std::vector<AgentMap> EvenAgents(int n, std::uint64_t seed, std::int64_t c = 4) {
  torch::manual_seed(seed);
  std::vector<AgentMap> agents;
  for (int i = 0; i < n; ++i) {
    agents.push_back(
        {torch::randn({c, 6, 8}),
         i == 0 ? torch::ones({1, 6, 8}) : (torch::rand({1, 6, 8}) > 0.3).to(torch::kFloat)});
  }
  return agents;
}

TEST(V2VNet, UntrainedLayersLeaveTheEgosMapAsItIs) {
  detail::V2VNetLayers v2v(4, 8, 2);
  v2v->eval();
  const std::vector<AgentMap> agents = EvenAgents(3, 7);
  EXPECT_TRUE(torch::equal(RunV2VNet(v2v, agents), agents[0].features));
}

TEST(V2VNet, ABlindSenderChangesNothingAndTheOrderOfTheSendersDoesNotMatter) {
  detail::V2VNetLayers v2v = RandomV2VNet(4);
  torch::NoGradGuard no_grad;
  std::vector<AgentMap> agents = EvenAgents(3, 8);
  const torch::Tensor fused = RunV2VNet(v2v, agents);
  // The senders' messages reach the ego: the checks below can fail.
  EXPECT_GT((fused - RunV2VNet(v2v, {agents[0]})).abs().max().item<double>(), 1e-3);
  EXPECT_TRUE(
      torch::allclose(RunV2VNet(v2v, {agents[0], agents[2], agents[1]}), fused, 1e-5, 1e-6));
  std::vector<AgentMap> with_blind = agents;
  with_blind[1].mask = torch::zeros_like(with_blind[1].mask);
  EXPECT_TRUE(torch::allclose(RunV2VNet(v2v, with_blind), RunV2VNet(v2v, {agents[0], agents[2]}),
                              1e-5, 1e-6));
}

TEST(V2VNet, GradientsReachEverySendersMap) {
  detail::V2VNetLayers v2v = RandomV2VNet(4);
  std::vector<AgentMap> agents = EvenAgents(3, 9);
  for (AgentMap& a : agents) a.features.requires_grad_(true);
  RunV2VNet(v2v, agents).pow(2).sum().backward();
  for (const AgentMap& a : agents) EXPECT_GT(a.features.grad().abs().sum().item<double>(), 0.0);
}

TEST(FeatureFusion, EachMethodByNameAndV2VNetOnlyOnWeightsTrainedForIt) {
  const Detector single(TinyDetectorConfig(8), 1);
  const std::vector<AgentMap> agents = EvenAgents(2, 10, 3 * 8);  // the tiny detector's map
  EXPECT_TRUE(torch::equal(FuseAgents("fcooper", agents, *single.state().net), MaxFusion(agents)));
  EXPECT_TRUE(
      torch::equal(FuseAgents("attfuse", agents, *single.state().net), AttentionFusion(agents)));
  try {
    FuseAgents("v2vnet", agents, *single.state().net);
    FAIL() << "v2vnet ran without its layers";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()),
              "feature fusion: v2vnet needs weights trained for it (codiff train fusion --method "
              "v2vnet); these have none of its layers");
  }
  EXPECT_THROW(FuseAgents("v2xvit", agents, *single.state().net), Error);
  DetectorConfig config = TinyDetectorConfig(8);
  config.trained_for = "v2vnet";
  const Detector v2vnet(config, 1);
  v2vnet.state().net->eval();
  EXPECT_TRUE(torch::equal(FuseAgents("v2vnet", agents, *v2vnet.state().net), agents[0].features));
}

}  // namespace
}  // namespace codiff::pipeline::fusion
