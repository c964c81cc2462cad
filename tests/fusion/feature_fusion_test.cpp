// The fusions against their definitions: masks exclude what an agent cannot see, the order of
// the senders does not matter, attention is a convex combination, and the untrained layers of
// V2VNet and V2X-ViT leave the ego's map as it is.
#include "pipeline/fusion/feature_fusion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "pipeline/detector/detector.h"
#include "pipeline/fusion/intermediate.h"
#include "sim/base/error.h"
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

// Its weights, which the TCM reuses for the base's latent, sum to 1 per cell and are 0 where an
// agent is blind; shapes that do not fit the agents are refused.
TEST(AttentionFusion, WeightsSumToOneAndLeaveBlindAgentsOut) {
  const std::vector<AgentMap> agents = RandomAgents(3, 4);
  const torch::Tensor weights = AttentionWeights(agents);
  EXPECT_TRUE(torch::allclose(weights.sum(0), torch::ones({weights.size(1), weights.size(2)})));
  for (std::size_t a = 1; a < agents.size(); ++a) {
    const torch::Tensor blind = agents[a].mask[0] < 0.5;
    ASSERT_GT(blind.sum().item<int>(), 0);
    EXPECT_EQ(weights[static_cast<std::int64_t>(a)].masked_select(blind).abs().max().item<float>(),
              0.0f);
  }
  EXPECT_THROW(WeightedSum(agents, weights.slice(0, 0, 2)), Error);
  EXPECT_THROW(WeightedSum(agents, weights.slice(2, 0, 1)), Error);
}

TEST(AttentionFusion, OverObserversGivesACellOnlyAPartnerObservedItsFeaturesWhole) {
  std::vector<AgentMap> agents = RandomAgents(3, 7);
  for (AgentMap& a : agents) a.mask = torch::ones({1, 6, 5});
  // Cell (1, 1): only agent 2 observed it; (4, 2): the ego and agent 1; (5, 4): nobody.
  for (AgentMap& a : agents) a.observed = torch::zeros({1, 6, 5});
  agents[2].observed[0][1][1] = 1.0f;
  agents[0].observed[0][4][2] = 1.0f, agents[1].observed[0][4][2] = 1.0f;
  const torch::Tensor fused = AttentionFusion(agents, /*observed_only=*/true);
  const torch::Tensor all = AttentionFusion(agents);
  using torch::indexing::Slice;
  EXPECT_TRUE(
      torch::equal(fused.index({Slice(), 1, 1}), agents[2].features.index({Slice(), 1, 1})));
  EXPECT_TRUE(torch::allclose(fused.index({Slice(), 5, 4}), all.index({Slice(), 5, 4})));
  // The two observers alone: AttFuse of the ego and agent 1 at that cell.
  const torch::Tensor both = AttentionFusion({agents[0], agents[1]});
  EXPECT_TRUE(
      torch::allclose(fused.index({Slice(), 4, 2}), both.index({Slice(), 4, 2}), 1e-5, 1e-6));
  // Without masks every agent counts as observing what it covers: plain AttFuse.
  for (AgentMap& a : agents) a.observed = torch::Tensor();
  EXPECT_TRUE(torch::allclose(AttentionFusion(agents, true), all));
}

TEST(AttentionFusion, AnUncheckedSenderJoinsEveryCellItSeesAndLeavesNoOneOut) {
  // Agent 1's pose no aligner confirmed: its mask claims it observed cell (1, 1), which nobody
  // else did, and not cell (3, 2), which the ego and agent 2 did and agent 3 did not.
  std::vector<AgentMap> agents = RandomAgents(4, 9);
  for (AgentMap& a : agents) a.mask = torch::ones({1, 6, 5}), a.observed = torch::zeros({1, 6, 5});
  agents[1].observed[0][1][1] = 1.0f;
  agents[0].observed[0][3][2] = 1.0f, agents[2].observed[0][3][2] = 1.0f;
  agents[1].unchecked = true;
  const torch::Tensor fused = AttentionFusion(agents, /*observed_only=*/true);
  const torch::Tensor all = AttentionFusion(agents);
  using torch::indexing::Slice;
  // (1, 1): its claim displaces no one, every agent takes part, as where nobody observed.
  EXPECT_TRUE(torch::allclose(fused.index({Slice(), 1, 1}), all.index({Slice(), 1, 1})));
  EXPECT_TRUE(torch::allclose(fused.index({Slice(), 5, 4}), all.index({Slice(), 5, 4})));
  // (3, 2): agent 3 is left out; agent 1 joins the two observers.
  const torch::Tensor joined = AttentionFusion({agents[0], agents[1], agents[2]});
  EXPECT_TRUE(
      torch::allclose(fused.index({Slice(), 3, 2}), joined.index({Slice(), 3, 2}), 1e-5, 1e-6));
  // Checked, agent 1 would be left out there too.
  agents[1].unchecked = false;
  const torch::Tensor observers = AttentionFusion({agents[0], agents[2]});
  EXPECT_TRUE(torch::allclose(AttentionFusion(agents, true).index({Slice(), 3, 2}),
                              observers.index({Slice(), 3, 2}), 1e-5, 1e-6));
}

TEST(ObservedCells, MarkTheCellOfEachPointAndItsMarginWithinTheHeightRange) {
  DetectorConfig config;  // 0.8 m head cells over [-48, 48]²: cell 60 starts at x = 0
  const torch::Tensor seen = ObservedCells(config, {0.1f, -20.0f}, {0.1f, 10.0f}, {1.0f, 9.0f});
  ASSERT_EQ(seen.sizes(), torch::IntArrayRef({1, config.head_ny(), config.head_nx()}));
  const int side = 2 * kObservedMargin + 1;  // the second point is above grid.z_max
  EXPECT_EQ(seen.sum().item<float>(), static_cast<float>(side * side));
  EXPECT_EQ(seen[0][60][60].item<float>(), 1.0f);
  EXPECT_EQ(seen[0][60 - kObservedMargin][60 + kObservedMargin].item<float>(), 1.0f);
  EXPECT_EQ(seen[0][60 + kObservedMargin + 1][60].item<float>(), 0.0f);
}

TEST(AttentionFusion, OverObserversNeverLeavesACellWithoutAnAgent) {
  // A sender that observed a cell its grid does not cover (its warped mask < 0.5) does not
  // count there: the ego, which covers every cell, keeps it (no softmax over nothing).
  std::vector<AgentMap> agents = RandomAgents(2, 8);
  agents[0].mask = torch::ones({1, 6, 5});
  agents[0].observed = torch::zeros({1, 6, 5});
  agents[1].mask = torch::zeros({1, 6, 5});
  agents[1].observed = torch::ones({1, 6, 5});
  const torch::Tensor fused = AttentionFusion(agents, /*observed_only=*/true);
  EXPECT_TRUE(torch::isfinite(fused).all().item<bool>());
  EXPECT_TRUE(torch::allclose(fused, agents[0].features));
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

// Learnt layers with the parameters whose names `drawn` accepts drawn at random (trained layers
// are not zero), in eval mode.
template <class Layers, class Accept>
Layers Randomised(Layers layers, Accept drawn) {
  torch::NoGradGuard no_grad;
  for (auto& p : layers->named_parameters()) {
    if (drawn(p.key())) p.value().normal_(0.0, 0.5);
  }
  layers->eval();
  return layers;
}

V2VNetLayers RandomV2VNet(std::int64_t channels) {
  torch::manual_seed(9);
  return Randomised(V2VNetLayers(static_cast<int>(channels), 8, 2),
                    [](const std::string& key) { return key.rfind("expand.", 0) == 0; });
}

torch::Tensor RunV2VNet(V2VNetLayers& v2v, const std::vector<AgentMap>& agents) {
  const StackedAgents s = Stack(agents);
  return v2v->forward(s.maps, s.masks);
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
  V2VNetLayers v2v(4, 8, 2);
  v2v->eval();
  const std::vector<AgentMap> agents = EvenAgents(3, 7);
  EXPECT_TRUE(torch::equal(RunV2VNet(v2v, agents), agents[0].features));
}

TEST(V2VNet, ABlindSenderChangesNothingAndTheOrderOfTheSendersDoesNotMatter) {
  V2VNetLayers v2v = RandomV2VNet(4);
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
  V2VNetLayers v2v = RandomV2VNet(4);
  std::vector<AgentMap> agents = EvenAgents(3, 9);
  for (AgentMap& a : agents) a.features.requires_grad_(true);
  RunV2VNet(v2v, agents).pow(2).sum().backward();
  for (const AgentMap& a : agents) EXPECT_GT(a.features.grad().abs().sum().item<double>(), 0.0);
}

// V2X-ViT's layers with every weight but the norms' drawn at random.
V2XViTLayers RandomV2XViT(std::int64_t channels) {
  torch::manual_seed(19);
  return Randomised(V2XViTLayers(static_cast<int>(channels), 8, 2, 2, std::vector<int>{2, 4}),
                    [](const std::string& key) { return key.find("norm") == std::string::npos; });
}

torch::Tensor RunV2XViT(V2XViTLayers& vit, const std::vector<AgentMap>& agents) {
  const StackedAgents s = Stack(agents);
  return vit->forward(s.maps, s.masks, s.infrastructure, s.delay_s);
}

TEST(V2XViT, UntrainedLayersLeaveTheEgosMapAsItIs) {
  V2XViTLayers vit(4, 8, 2, 2, std::vector<int>{2, 4});
  vit->eval();
  const std::vector<AgentMap> agents = EvenAgents(3, 7);
  EXPECT_TRUE(torch::equal(RunV2XViT(vit, agents), agents[0].features));
}

TEST(V2XViT, ABlindSenderChangesNothingAndTheOrderOfTheSendersDoesNotMatter) {
  V2XViTLayers vit = RandomV2XViT(4);
  torch::NoGradGuard no_grad;
  std::vector<AgentMap> agents = EvenAgents(3, 8);
  agents[2].infrastructure = true, agents[2].delay_s = 0.2;
  const torch::Tensor fused = RunV2XViT(vit, agents);
  EXPECT_GT((fused - RunV2XViT(vit, {agents[0]})).abs().max().item<double>(), 1e-3);
  EXPECT_TRUE(
      torch::allclose(RunV2XViT(vit, {agents[0], agents[2], agents[1]}), fused, 1e-4, 1e-5));
  std::vector<AgentMap> with_blind = agents;
  with_blind[1].mask = torch::zeros_like(with_blind[1].mask);
  EXPECT_TRUE(torch::allclose(RunV2XViT(vit, with_blind), RunV2XViT(vit, {agents[0], agents[2]}),
                              1e-4, 1e-5));
}

TEST(V2XViT, AMessagesAgeAndItsSendersTypeChangeWhatItContributes) {
  V2XViTLayers vit = RandomV2XViT(4);
  torch::NoGradGuard no_grad;
  std::vector<AgentMap> agents = EvenAgents(2, 11);
  const torch::Tensor fresh = RunV2XViT(vit, agents);
  agents[1].delay_s = 0.3;
  const torch::Tensor old = RunV2XViT(vit, agents);
  EXPECT_GT((old - fresh).abs().max().item<double>(), 1e-3);
  agents[1].infrastructure = true;
  EXPECT_GT((RunV2XViT(vit, agents) - old).abs().max().item<double>(), 1e-3);
}

TEST(V2XViT, TheDelaySinusoidIsSinAndCosOfTheAgeInTicks) {
  V2XViTLayers vit(4, 8, 1, 2, std::vector<int>{2, 4});
  const torch::Tensor p = vit->DelaySinusoid(0.3);  // 3 ticks of 100 ms
  ASSERT_EQ(p.size(0), 8);
  for (int i = 0; i < 4; ++i) {
    const double angle = 3.0 / std::pow(10000.0, 2.0 * i / 8.0);
    EXPECT_NEAR(p[2 * i].item<double>(), std::sin(angle), 1e-6) << i;
    EXPECT_NEAR(p[2 * i + 1].item<double>(), std::cos(angle), 1e-6) << i;
  }
}

TEST(V2XViT, AWindowOfTheWholeMapIsFullSelfAttention) {
  torch::manual_seed(23);
  WindowAttention window(4, 1, std::vector<int>{4});  // one head, one branch of 4 × 4 cells
  torch::NoGradGuard no_grad;
  const torch::Tensor map = torch::randn({4, 4, 4});
  auto& qkv = *window->named_children()["qkv"]->as<torch::nn::Linear>();
  auto& out = *window->named_children()["out"]->as<torch::nn::Linear>();
  const std::vector<torch::Tensor> p = qkv.forward(map.view({16, 4})).chunk(3, -1);
  // The relative-position bias starts at zero; sqrt(d) = 2.
  const torch::Tensor expected =
      out.forward(torch::softmax(p[0].matmul(p[1].t()) / 2.0, -1).matmul(p[2]));
  EXPECT_TRUE(torch::allclose(window->forward(map).view({16, 4}), expected, 1e-5, 1e-6));
}

TEST(V2XViT, APaddedWindowAttendsOnlyToItsRealCells) {
  torch::manual_seed(31);
  WindowAttention window(4, 1, std::vector<int>{4});
  torch::NoGradGuard no_grad;
  const torch::Tensor map = torch::randn({3, 3, 4});  // padded to 4 × 4: 9 real cells
  auto& qkv = *window->named_children()["qkv"]->as<torch::nn::Linear>();
  auto& out = *window->named_children()["out"]->as<torch::nn::Linear>();
  const std::vector<torch::Tensor> p = qkv.forward(map.reshape({9, 4})).chunk(3, -1);
  const torch::Tensor expected =
      out.forward(torch::softmax(p[0].matmul(p[1].t()) / 2.0, -1).matmul(p[2]));
  EXPECT_TRUE(torch::allclose(window->forward(map).reshape({9, 4}), expected, 1e-5, 1e-6));
}

TEST(V2XViT, WindowsAreIndependentAndAMapNotAMultipleOfTheWindowKeepsItsShape) {
  torch::manual_seed(29);
  WindowAttention window(4, 1, std::vector<int>{2});
  torch::NoGradGuard no_grad;
  const torch::Tensor map = torch::randn({4, 4, 4});
  torch::Tensor changed = map.clone();
  changed.narrow(0, 0, 2).narrow(1, 0, 2).normal_();  // the window of cells (0..1, 0..1)
  const torch::Tensor a = window->forward(map), b = window->forward(changed);
  // Cells (2..3, 2..3) are another window: untouched.
  EXPECT_TRUE(torch::equal(a.narrow(0, 2, 2).narrow(1, 2, 2), b.narrow(0, 2, 2).narrow(1, 2, 2)));
  EXPECT_FALSE(
      torch::allclose(a.narrow(0, 0, 2).narrow(1, 0, 2), b.narrow(0, 0, 2).narrow(1, 0, 2)));
  EXPECT_EQ(window->forward(torch::randn({3, 5, 4})).sizes(), (std::vector<std::int64_t>{3, 5, 4}));
  EXPECT_THROW(WindowAttention(4, 3, std::vector<int>{2, 4}),
               Error);  // 3 heads over 2 windows
}

TEST(FeatureFusion, EachMethodByNameAndTheLearntOnesOnlyOnWeightsTrainedForThem) {
  const Detector single = MakeMethodDetector(TinyDetectorConfig(8), 1);
  const std::vector<AgentMap> agents = EvenAgents(2, 10, 3 * 8);  // the tiny detector's map
  EXPECT_TRUE(torch::equal(FuseAgents("fcooper", agents, LayersOf(single)), MaxFusion(agents)));
  EXPECT_TRUE(
      torch::equal(FuseAgents("attfuse", agents, LayersOf(single)), AttentionFusion(agents)));
  try {
    FuseAgents("v2vnet", agents, LayersOf(single));
    FAIL() << "v2vnet ran without its layers";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()),
              "feature fusion: v2vnet needs weights trained for it (codiff train fusion --method "
              "v2vnet); these have none of its layers");
  }
  EXPECT_THROW(FuseAgents("v2xvit", agents, LayersOf(single)), Error);
  EXPECT_THROW(FuseAgents("where2comm", agents, LayersOf(single)), Error);
  for (const char* method : {"v2vnet", "v2xvit"}) {
    DetectorConfig config = TinyDetectorConfig(8);
    config.trained_for = method;
    const Detector learnt = MakeMethodDetector(config, 1);
    EXPECT_TRUE(torch::equal(FuseAgents(method, agents, LayersOf(learnt)), agents[0].features))
        << method;
  }
}

TEST(MethodLayers, AMethodsWeightsLoadWholeOnlyWithItsLayersAttached) {
  DetectorConfig config = TinyDetectorConfig(8);
  config.trained_for = "v2vnet";
  const Detector trained = MakeMethodDetector(config, 5);
  ASSERT_TRUE(LayersOf(trained).v2vnet);
  EXPECT_FALSE(LayersOf(trained).v2xvit || LayersOf(trained).tcm);
  const std::string path =
      (std::filesystem::path(testing::TempDir()) / "method_layers_v2vnet.pt").string();
  trained.Save(path);
  // Read as a single-agent detector's, its layers would be dropped: refused, naming them.
  try {
    Detector::Load(path);
    FAIL() << "a method's weights loaded without its layers";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'v2vnet' layers"), std::string::npos) << e.what();
  }
  const Detector loaded = LoadMethodWeights(path);
  const auto saved = net::Network(trained).named_parameters();
  const auto read = net::Network(loaded).named_parameters();
  ASSERT_EQ(read.size(), saved.size());
  for (const auto& item : saved) {
    ASSERT_NE(read.find(item.key()), nullptr) << item.key();
    EXPECT_TRUE(torch::equal(*read.find(item.key()), item.value())) << item.key();
  }
  EXPECT_EQ(LayersOf(loaded).v2vnet->parameters().size(),
            LayersOf(trained).v2vnet->parameters().size());
  std::filesystem::remove(path);
}

TEST(MethodLayers, ASingleAgentDetectorHasNone) {
  const Detector single = MakeMethodDetector(TinyDetectorConfig(8), 1);
  const MethodLayers layers = LayersOf(single);
  EXPECT_FALSE(layers.v2vnet || layers.v2xvit || layers.tcm);
  for (const auto& item : net::Network(single).named_parameters()) {
    EXPECT_FALSE(net::Network(single).IsAttached(item.key())) << item.key();
  }
}

}  // namespace
}  // namespace codiff::pipeline::fusion
