// Intermediate fusion end to end on a small untrained detector: with no sender, or a sender that
// sees exactly what the ego sees, every method reproduces the single-agent detector.
#include "pipeline/fusion/intermediate.h"

#include <gtest/gtest.h>

#include <cmath>

#include "pipeline/calib/se2.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/fusion/feature_map_impl.h"
#include "pipeline/fusion/warp.h"
#include "sim/base/error.h"
#include "sim/base/random.h"
#include "tests/detector/tiny_detector.h"

namespace codiff::pipeline::fusion {
namespace {

DetectorConfig SmallConfig() {
  DetectorConfig c = TinyDetectorConfig(8);
  c.postprocess.score_threshold = 0.0;  // an untrained head scores ~0.01: keep its peaks
  return c;
}

DetectorSample Cloud(std::uint64_t seed) {
  Rng rng(seed);
  DetectorSample s;
  for (int i = 0; i < 4000; ++i) {
    s.x.push_back(static_cast<float>(-12 + 24 * rng.Uniform()));
    s.y.push_back(static_cast<float>(-12 + 24 * rng.Uniform()));
    s.z.push_back(static_cast<float>(2 * rng.Uniform()));
    s.intensity.push_back(static_cast<float>(rng.Uniform()));
  }
  return s;
}

void ExpectSame(const std::vector<Detection>& a, const std::vector<Detection>& b) {
  ASSERT_FALSE(a.empty());
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_NEAR(a[i].score, b[i].score, 1e-5) << i;
    EXPECT_NEAR((a[i].box.center - b[i].box.center).norm(), 0.0, 1e-4) << i;
  }
}

TEST(IntermediateFusion, AloneOrWithATwinSenderEveryMethodIsTheSingleAgentDetector) {
  sim::PlanarPose pose;
  pose.position = {100.0, -40.0, 1.9};
  pose.yaw = 0.7;
  for (const std::string& method : IntermediateMethods()) {
    SCOPED_TRACE(method);
    // The TCM's untrained codec is no identity (its own tests are in tests/tcm).
    if (method.rfind("codiff", 0) == 0) continue;
    // The learnt layers as they start (adding zero to the ego's map).
    DetectorConfig config = SmallConfig();
    if (method == "v2vnet" || method == "v2xvit") config.trained_for = method;
    const Detector detector = MakeMethodDetector(config, 3);
    const DetectorSample sample = Cloud(1);
    const FeatureMap map = EncodeAgent(detector, sample, /*scales=*/true);
    ASSERT_FALSE(map.empty());
    const std::vector<Detection> single = detector.DetectInGroundFrame(sample);
    ExpectSame(IntermediateFusion(detector, method, {&map, pose}, {}), single);
    // A sender at the ego's own pose with the ego's own sweep adds nothing.
    ExpectSame(IntermediateFusion(detector, method, {&map, pose}, {{&map, pose}}), single);
  }
}

TEST(IntermediateFusion, AFarSenderIsMaskedOut) {
  const Detector detector = MakeMethodDetector(SmallConfig(), 3);
  const FeatureMap ego = EncodeAgent(detector, Cloud(1)), other = EncodeAgent(detector, Cloud(2));
  sim::PlanarPose ego_pose, far;
  far.position = {200.0, 0.0, 0.0};  // its grid does not reach the ego's
  const std::vector<Detection> alone =
      IntermediateFusion(detector, "fcooper", {&ego, ego_pose}, {});
  ExpectSame(IntermediateFusion(detector, "fcooper", {&ego, ego_pose}, {{&other, far}}), alone);
  // The same sender next to the ego does change what it detects: the check above can fail.
  sim::PlanarPose near;
  near.position = {3.0, 1.0, 0.0};
  const std::vector<Detection> joined =
      IntermediateFusion(detector, "fcooper", {&ego, ego_pose}, {{&other, near}});
  bool differs = joined.size() != alone.size();
  for (std::size_t i = 0; !differs && i < joined.size(); ++i) {
    differs = std::abs(joined[i].score - alone[i].score) > 1e-4;
  }
  EXPECT_TRUE(differs);
}

TEST(IntermediateFusion, MessageSizeIsTheMapInFloat32) {
  const Detector detector = MakeMethodDetector(SmallConfig(), 3);
  const FeatureMap map = EncodeAgent(detector, Cloud(1), /*scales=*/true);
  const DetectorConfig& c = detector.config();
  EXPECT_EQ(map.channels(), 3 * c.network.upsample_channels);
  EXPECT_EQ(map.bits(), map.channels() * c.head_nx() * c.head_ny() * 32);
  // Every backbone scale: block i has channels[i] at 2^i head cells per cell.
  std::int64_t scales = 0;
  for (std::size_t i = 0; i < c.network.channels.size(); ++i) {
    scales += c.network.channels[i] * (c.head_nx() >> i) * (c.head_ny() >> i) * 32;
  }
  EXPECT_EQ(map.scale_bits(), scales);
  EXPECT_EQ(MessageBits("coalign", map), scales);
  EXPECT_EQ(MessageBits("fcooper", map), map.bits());
  EXPECT_TRUE(EncodeAgent(detector, DetectorSample{}).empty());
}

TEST(IntermediateFusion, UnknownMethodIsAnError) {
  Detector detector = MakeMethodDetector(SmallConfig(), 3);
  const FeatureMap map = EncodeAgent(detector, Cloud(1));
  try {
    IntermediateFusion(detector, "where2comm", {&map, {}}, {});
    FAIL() << "accepted an unknown method";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()),
              "intermediate fusion: unknown method 'where2comm' (fcooper | fcooper-mc | attfuse | "
              "coalign | v2vnet | v2xvit | codiff | codiff-latent | codiff-base)");
  }
  // The TCM's sampling is a setting of weights that have it, checked by name.
  EXPECT_THROW(SetTcmSampling(&detector, "ddpm", 2, -1), Error);
  EXPECT_EQ(DescribeTcmSampling(detector), "");
  DetectorConfig config = SmallConfig();
  config.trained_for = "codiff";
  config.tcm.compression_rate = 8, config.tcm.width = 8;
  Detector codiff = MakeMethodDetector(config, 3);
  EXPECT_EQ(DescribeTcmSampling(codiff),
            "ddim 1 step from t_start 250 of 1000 (cosine), full decode, base observed");
  SetTcmSampling(&codiff, "ddpm", 8, 100);
  EXPECT_EQ(DescribeTcmSampling(codiff),
            "ddpm 8 steps from t_start 100 of 1000 (cosine), full decode, base observed");
  try {
    SetTcmSampling(&codiff, "euler", -1, -1);
    FAIL() << "an unknown sampler was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tcm.sampler"), std::string::npos) << e.what();
  }
  EXPECT_THROW(SetTcmSampling(&codiff, "", 200, 100), Error);  // k > t_start + 1
  SetTcmBase(&codiff, "all");
  EXPECT_EQ(DescribeTcmSampling(codiff),
            "ddpm 8 steps from t_start 100 of 1000 (cosine), full decode, base all");
  try {
    SetTcmBase(&codiff, "some");
    FAIL() << "an unknown base fusion was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tcm.base"), std::string::npos) << e.what();
  }
  EXPECT_THROW(SetTcmBase(&detector, "all"), Error);  // weights without a TCM
  EXPECT_EQ(TcmFallbacks(codiff), 0);
  // CoDiff and its ablation need weights with the TCM's layers.
  for (const char* method : {"codiff", "codiff-latent", "codiff-base"}) {
    try {
      IntermediateFusion(detector, method, {&map, {}}, {});
      FAIL() << method << " ran without the TCM's layers";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("codiff train tcm"), std::string::npos) << e.what();
    }
  }
  // A multi-scale method needs the scales in the ego's map.
  EXPECT_THROW(IntermediateFusion(detector, "coalign", {&map, {}}, {}), Error);
  EXPECT_FALSE(map.has_scales());
  EXPECT_TRUE(EncodeAgent(detector, Cloud(1), /*scales=*/true).has_scales());
}

TEST(IntermediateFusion, OneForwardPassGivesTheMapAndTheDetectorsBoxes) {
  const Detector detector = MakeMethodDetector(SmallConfig(), 3);
  const DetectorSample sample = Cloud(4);
  const EncodedAgent encoded = EncodeAndDetect(detector, sample);
  ExpectSame(encoded.boxes, detector.DetectInGroundFrame(sample));
  EXPECT_TRUE(
      torch::equal(encoded.map.impl()->features, EncodeAgent(detector, sample).impl()->features));
}

TEST(IntermediateFusion, AMapOfAnotherShapeOrWithNonFiniteValuesIsRefusedAndTheEgoAnswers) {
  // With V2VNet's layers, which the other methods leave unused: every method but V2X-ViT and
  // CoDiff runs on it, and those two on weights with their own layers.
  DetectorConfig config = SmallConfig();
  config.trained_for = "v2vnet";
  const Detector detector = MakeMethodDetector(config, 3);
  config.trained_for = "v2xvit";
  const Detector v2xvit = MakeMethodDetector(config, 3);
  config.trained_for = "codiff";
  config.tcm.compression_rate = 8, config.tcm.width = 8;
  config.tcm.timesteps = 100, config.tcm.start_step = 30;
  const Detector codiff = MakeMethodDetector(config, 3);
  const FeatureMap ego = EncodeAgent(detector, Cloud(1), /*scales=*/true),
                   other = EncodeAgent(detector, Cloud(2), /*scales=*/true);
  const FeatureMap poisoned = WithNonFiniteCells(other);
  EXPECT_EQ(CheckReceivedMap(other, ego), "");
  EXPECT_EQ(CheckReceivedMap(poisoned, ego), "feature map with non-finite values");
  auto half = std::make_shared<FeatureMap::Impl>();
  half->features = other.impl()->features.slice(/*dim=*/1, 0, 5).clone();
  const FeatureMap small(half);
  EXPECT_NE(CheckReceivedMap(small, ego)
                .find("feature map of shape [" + std::to_string(ego.channels()) + ", 5, "),
            std::string::npos)
      << CheckReceivedMap(small, ego);
  // The scales are checked too: their count, and their values; scales the ego's map does not
  // keep are not read.
  EXPECT_EQ(CheckReceivedMap(EncodeAgent(detector, Cloud(2)), ego),
            "feature map with 0 scales, expected 3");
  EXPECT_EQ(CheckReceivedMap(poisoned, EncodeAgent(detector, Cloud(1))),
            "feature map with non-finite values");  // its neck's map is poisoned too
  auto neck_only = std::make_shared<FeatureMap::Impl>(*other.impl());
  neck_only->scales[2] = poisoned.impl()->scales[2];
  EXPECT_EQ(CheckReceivedMap(FeatureMap(neck_only), EncodeAgent(detector, Cloud(1))), "");
  auto bad_scale = std::make_shared<FeatureMap::Impl>(*other.impl());
  bad_scale->scales[2] = poisoned.impl()->scales[2];
  EXPECT_EQ(CheckReceivedMap(FeatureMap(bad_scale), ego), "feature map with non-finite values");
  // A sender's observation mask (ObservedCells) is checked as its map: shape and 0s and 1s.
  ASSERT_TRUE(other.impl()->observed.defined());
  auto wide = std::make_shared<FeatureMap::Impl>(*other.impl());
  wide->observed = torch::ones({1, 5, 5});
  EXPECT_NE(CheckReceivedMap(FeatureMap(wide), ego).find("observation mask of shape [1, 5, 5]"),
            std::string::npos);
  auto grey = std::make_shared<FeatureMap::Impl>(*other.impl());
  grey->observed = other.impl()->observed * 0.5;
  EXPECT_EQ(CheckReceivedMap(FeatureMap(grey), ego), "observation mask not of 0s and 1s");
  sim::PlanarPose pose;
  pose.position = {2.0, 1.0, 0.0};
  const FeatureMap other_latent = LatentMessage(codiff, other);
  for (const std::string& method : IntermediateMethods()) {
    SCOPED_TRACE(method);
    const Detector& fusing = method == "v2xvit"               ? v2xvit
                             : method.rfind("codiff", 0) == 0 ? codiff
                                                              : detector;
    const std::vector<Detection> alone = IntermediateFusion(fusing, method, {&ego, {}}, {});
    // codiff-latent's senders send latents: a poisoned one and one of another shape.
    const bool latent = SendsLatent(method);
    const FeatureMap bad_value = latent ? WithNonFiniteCells(other_latent) : poisoned;
    auto small_latent = std::make_shared<FeatureMap::Impl>();
    small_latent->latent = other_latent.impl()->latent.slice(0, 0, 1).clone();
    const FeatureMap bad_shape = latent ? FeatureMap(small_latent) : small;
    std::vector<std::string> refused;
    const std::vector<Detection> boxes = IntermediateFusion(
        fusing, method, {&ego, {}}, {{&bad_value, pose}, {&bad_shape, pose}}, &refused);
    ExpectSame(boxes, alone);
    ASSERT_EQ(refused.size(), 2u);
    EXPECT_EQ(refused[0],
              latent ? "latent with non-finite values" : "feature map with non-finite values");
    EXPECT_NE(refused[1], "");
    // A map where a latent is due, or the other way round.
    refused.clear();
    (void)IntermediateFusion(fusing, method, {&ego, {}}, {{latent ? &other : &other_latent, pose}},
                             &refused);
    EXPECT_EQ(refused[0], latent ? "a feature map where a latent was expected"
                                 : "a latent where a feature map was expected");
  }
}

// WarpMaps hands out the maps IntermediateFusion fuses: F-Cooper's max over them, decoded by
// DecodeFusedMap, is fcooper's boxes bit for bit; a refused map is left out with its reason.
TEST(IntermediateFusion, WarpedMapsAreWhatTheFusionFusesAndTheHeadsDecodeAFusedOne) {
  const Detector detector = MakeMethodDetector(SmallConfig(), 3);
  const FeatureMap ego = EncodeAgent(detector, Cloud(1)), near = EncodeAgent(detector, Cloud(2)),
                   far = EncodeAgent(detector, Cloud(3));
  const FeatureMap poisoned = WithNonFiniteCells(near);
  sim::PlanarPose ego_pose, a, b;
  ego_pose.position = {10.0, 5.0, 1.8};
  a.position = {13.0, 6.0, 1.8}, a.yaw = 0.3;
  b.position = {4.0, -20.0, 1.8}, b.yaw = -2.0;
  const std::vector<PlacedMap> others{{&near, a, 0.1}, {&poisoned, a}, {&far, b, 0.3}};
  std::vector<std::string> refused;
  const WarpedMaps maps = WarpMaps(detector, {&ego, ego_pose}, others, &refused);
  ASSERT_EQ(maps.senders(), 2);
  EXPECT_EQ(refused, (std::vector<std::string>{"", "feature map with non-finite values", ""}));
  const WarpedMaps::Impl& w = *maps.impl();
  const torch::Tensor& own = ego.impl()->features;
  EXPECT_TRUE(torch::equal(w.ego[0], own));
  EXPECT_EQ(w.senders.sizes(),
            (std::vector<std::int64_t>{2, own.size(0), own.size(1), own.size(2)}));
  EXPECT_EQ(w.masks.sizes(), (std::vector<std::int64_t>{2, 1, own.size(1), own.size(2)}));
  EXPECT_TRUE(torch::allclose(w.ages, torch::tensor({0.1f, 0.3f})));
  // Partly covered: the rotated, shifted grids leave cells of the ego's outside them.
  EXPECT_LT(w.masks[1].sum().item<double>(), static_cast<double>(own.size(1) * own.size(2)));
  EXPECT_TRUE(torch::equal(w.senders * (1 - w.masks), torch::zeros_like(w.senders)));
  const torch::Tensor lowest = torch::full_like(w.senders, -INFINITY);
  auto fused = std::make_shared<FeatureMap::Impl>();
  fused->features = torch::cat({w.ego, torch::where(w.masks > 0.5, w.senders, lowest)}).amax(0);
  const std::vector<Detection> mine = DecodeFusedMap(detector, FeatureMap(fused));
  const std::vector<Detection> fcooper =
      IntermediateFusion(detector, "fcooper", {&ego, ego_pose}, others);
  ASSERT_FALSE(fcooper.empty());
  ASSERT_EQ(mine.size(), fcooper.size());
  for (std::size_t i = 0; i < mine.size(); ++i) {
    EXPECT_EQ(mine[i].score, fcooper[i].score) << i;
    EXPECT_EQ(mine[i].box.center, fcooper[i].box.center) << i;
  }
  // No sender: K = 0; no ego map: nothing to fuse.
  const WarpedMaps alone = WarpMaps(detector, {&ego, ego_pose}, {});
  EXPECT_EQ(alone.impl()->senders.size(0), 0);
  EXPECT_EQ(alone.impl()->ages.numel(), 0);
  const FeatureMap none;
  EXPECT_TRUE(WarpMaps(detector, {&none, ego_pose}, others).empty());
  auto half = std::make_shared<FeatureMap::Impl>();
  half->features = own.slice(/*dim=*/1, 0, 5).clone();
  EXPECT_THROW(DecodeFusedMap(detector, FeatureMap(half)), Error);
}

// codiff-latent's message: the TCM codec's latent, C / τ channels, which the ego warps into its
// frame and decodes there.
TEST(IntermediateFusion, ALatentMessageIsOneTauthOfTheMapAndTheEgoDecodesItWarped) {
  DetectorConfig config = SmallConfig();
  config.trained_for = "codiff";
  config.tcm.compression_rate = 8, config.tcm.width = 8;
  const Detector codiff = MakeMethodDetector(config, 3);
  const FeatureMap map = EncodeAgent(codiff, Cloud(1), /*scales=*/false);
  const FeatureMap sent = LatentMessage(codiff, map);
  const torch::Tensor& f = map.impl()->features;
  ASSERT_TRUE(sent.is_latent());
  const torch::Tensor z = sent.impl()->latent;
  ASSERT_EQ(z.sizes(), (std::vector<std::int64_t>{f.size(0) / 8, f.size(1), f.size(2)}));
  EXPECT_EQ(sent.channels(), f.size(0) / 8);
  EXPECT_EQ(sent.bits(), map.bits() / 8);  // C / 8 latent channels, float32
  EXPECT_EQ(sent.bits(), f.size(0) / 8 * f.size(1) * f.size(2) * 32);
  EXPECT_EQ(MessageBits("codiff-latent", sent), sent.bits() + f.size(1) * f.size(2));
  EXPECT_FALSE(sent.has_scales());
  EXPECT_TRUE(LatentMessage(codiff, sent).impl() == sent.impl());  // a latent stays one
  const std::int64_t c = f.size(0) / 8;
  EXPECT_EQ(CheckReceivedMap(sent, map, c), "");
  auto huge = std::make_shared<FeatureMap::Impl>();
  huge->latent = torch::full_like(z, 1e6);  // finite, but it would decode to infinities
  EXPECT_NE(CheckReceivedMap(FeatureMap(huge), map, c).find("beyond"), std::string::npos);
  EXPECT_THROW(CheckReceivedMap(map, sent, c), Error);  // the ego's own map is never a latent
  EXPECT_TRUE(LatentMessage(codiff, FeatureMap()).empty());
  try {
    LatentMessage(MakeMethodDetector(SmallConfig(), 3), map);
    FAIL() << "a latent without a codec";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no TCM codec"), std::string::npos) << e.what();
  }
  // At the ego: the latent warped (here 2 cells to the right and a quarter turn), masked, and
  // its decoding masked; the condition's latent is the warped one.
  torch::NoGradGuard no_grad;
  tcm::LatentCodec codec = LayersOf(codiff).tcm->codec();
  const FeatureGrid grid = FeatureGrid::OfDetector(codiff.config());
  const double cell = (grid.x_max - grid.x_min) / static_cast<double>(grid.nx);
  const calib::Pose2d X_e_s{2 * cell, 0.0, M_PI / 2};
  LevelAgents agents(codiff.config(), {f}, /*infrastructure=*/false);
  agents.AddLatent(z, codec, X_e_s, /*infrastructure=*/true, 0.1);
  ASSERT_EQ(agents.levels()[0].size(), 2u);
  const AgentMap& a = agents.levels()[0][1];
  const WarpedFeatures w = WarpToEgo(z, X_e_s, grid);
  EXPECT_TRUE(torch::allclose(a.latent, w.features * w.mask));
  EXPECT_TRUE(torch::equal(a.mask, w.mask));
  EXPECT_TRUE(torch::allclose(a.features, codec->Decode(a.latent.unsqueeze(0))[0] * w.mask));
  EXPECT_EQ(a.features.sizes(), f.sizes());
  EXPECT_TRUE(a.infrastructure);
  EXPECT_DOUBLE_EQ(a.delay_s, 0.1);
  EXPECT_GT(w.mask.sum().item<double>(), 0.5 * static_cast<double>(grid.nx * grid.ny));
  EXPECT_LT(w.mask.sum().item<double>(), static_cast<double>(grid.nx * grid.ny));
  // The whole fusion takes it; a multi-scale level set cannot.
  EXPECT_NO_THROW(IntermediateFusion(codiff, "codiff-latent", {&map, {}}, {{&sent, {}}}));
  LevelAgents scales(codiff.config(), {f, f}, false);
  EXPECT_THROW(scales.AddLatent(z, codec, X_e_s, false, 0.0), Error);
}

}  // namespace
}  // namespace codiff::pipeline::fusion
