// The TCM's networks against what they promise: L_cmp against the KL divergence of unit
// Gaussians in closed form, the codec's and the denoiser's shapes, the condition slots, the
// untrained denoiser (zero output), the condition modes, and the run-time fusion's determinism
// and fallback.
#include "pipeline/tcm/tcm_layers.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "sim/base/error.h"

namespace codiff::pipeline::tcm {
namespace {

torch::Tensor Random(std::vector<std::int64_t> shape, std::uint64_t seed) {
  auto generator = at::make_generator<at::CPUGeneratorImpl>(seed);
  return torch::randn(shape, generator, torch::TensorOptions().dtype(torch::kFloat32));
}

// KL(N(m1, s1²) ‖ N(m2, s2²)) per element, summed, in double precision.
double GaussianKl(const torch::Tensor& m1, double s1, const torch::Tensor& m2, double s2) {
  const torch::Tensor a = m1.to(torch::kFloat64), b = m2.to(torch::kFloat64);
  return (std::log(s2 / s1) + (s1 * s1 + (a - b).pow(2)) / (2 * s2 * s2) - 0.5)
      .sum()
      .item<double>();
}

TEST(CompressionLoss, IsTheKlOfUnitGaussiansPerElement) {
  const torch::Tensor f = Random({2, 16, 5, 7}, 1), g = Random({2, 16, 5, 7}, 2);
  EXPECT_NEAR(CompressionLoss(f, g).item<double>(), GaussianKl(f, 1.0, g, 1.0) / f.numel(), 1e-6);
  EXPECT_EQ(CompressionLoss(f, f).item<double>(), 0.0);
  // A per-cell offset is not free, unlike under a softmax over channels: ½ c² per element.
  const torch::Tensor offset = torch::full({2, 1, 5, 7}, 0.3f);
  EXPECT_NEAR(CompressionLoss(f, f + offset).item<double>(), 0.5 * 0.09, 1e-6);
  EXPECT_THROW(CompressionLoss(f, g.slice(1, 0, 8)), Error);
}

TEST(LatentCodec, CompressesChannelsOnlyAndDecodesNonNegativeMaps) {
  torch::NoGradGuard no_grad;
  LatentCodec codec(64, 2);  // τ = 32
  codec->eval();
  const torch::Tensor f = torch::relu(Random({3, 64, 9, 11}, 3));
  const torch::Tensor z = codec->Encode(f);
  EXPECT_EQ(z.sizes(), (std::vector<std::int64_t>{3, 2, 9, 11}));
  const torch::Tensor r = codec->Decode(z);
  EXPECT_EQ(r.sizes(), f.sizes());
  EXPECT_GE(r.min().item<float>(), 0.0f);
  try {
    codec->Decode(torch::zeros({1, 4, 9, 11}));
    FAIL() << "a latent of another compression rate was decoded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("compression to 2 channels"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(codec->Encode(torch::zeros({1, 32, 9, 11})), Error);
}

TEST(ConditionSlots, FillTheFirstSlotsAndMaskTheRest) {
  const torch::Tensor latents = Random({2, 3, 4, 5}, 4);
  torch::Tensor masks = torch::ones({2, 1, 4, 5});
  masks[1].index_put_({0, 0}, 0.0);  // the sender does not see one cell
  const ConditionSlots s = PackSlots(latents, masks, 4);
  EXPECT_EQ(s.latents.sizes(), (std::vector<std::int64_t>{1, 4, 3, 4, 5}));
  EXPECT_EQ(s.masks.sizes(), (std::vector<std::int64_t>{1, 4, 1, 4, 5}));
  EXPECT_TRUE(torch::equal(s.latents[0][0], latents[0]));
  EXPECT_EQ(s.latents[0][1].index({torch::indexing::Slice(), 0, 0}).abs().sum().item<float>(),
            0.0f);  // masked cell
  EXPECT_FLOAT_EQ(s.latents[0][1][0][1][1].item<float>(), latents[1][0][1][1].item<float>());
  EXPECT_EQ(s.latents[0].slice(0, 2).abs().sum().item<float>(), 0.0f);
  EXPECT_EQ(s.masks[0].slice(0, 2).sum().item<float>(), 0.0f);
  // More agents than slots: the first ones.
  EXPECT_TRUE(torch::equal(PackSlots(latents, masks, 1).latents[0][0], latents[0]));
  EXPECT_THROW(PackSlots(latents, masks.slice(2, 0, 3), 4), Error);
}

TEST(TimestepEmbedding, IsSinesThenCosinesOfGeometricFrequencies) {
  const torch::Tensor e = TimestepEmbedding(torch::tensor({0, 7}, torch::kInt64), 8);
  ASSERT_EQ(e.sizes(), (std::vector<std::int64_t>{2, 8}));
  for (int i = 0; i < 4; ++i) {
    EXPECT_FLOAT_EQ(e[0][i].item<float>(), 0.0f);
    EXPECT_FLOAT_EQ(e[0][4 + i].item<float>(), 1.0f);
    const double w = std::pow(10000.0, -i / 4.0);
    EXPECT_NEAR(e[1][i].item<float>(), std::sin(7 * w), 1e-5);
    EXPECT_NEAR(e[1][4 + i].item<float>(), std::cos(7 * w), 1e-5);
  }
}

// A denoiser whose output layer is no longer zero, so that its inputs show.
DenoiserNet Awake(Condition condition, int latent = 3, int slots = 2) {
  DenoiserNet net(latent, slots, condition, 8);
  torch::NoGradGuard no_grad;
  for (auto& p : net->named_parameters()) {
    if (p.key().rfind("out.", 0) == 0) p.value().copy_(0.1 * Random(p.value().sizes().vec(), 5));
  }
  net->eval();
  return net;
}

TEST(Denoiser, StartsAtZeroAndKeepsOddShapes) {
  torch::NoGradGuard no_grad;
  DenoiserNet net(3, 2, Condition::kConcat, 8);
  const torch::Tensor z = Random({2, 3, 13, 10}, 6);
  const ConditionSlots c = PackSlots(Random({2, 3, 13, 10}, 7), torch::ones({2, 1, 13, 10}), 2);
  const ConditionSlots batch{torch::cat({c.latents, c.latents}), torch::cat({c.masks, c.masks})};
  const torch::Tensor eps = net->forward(z, torch::tensor({0, 5}, torch::kInt64), batch);
  EXPECT_EQ(eps.sizes(), z.sizes());
  EXPECT_EQ(eps.abs().max().item<float>(), 0.0f);
  EXPECT_EQ(Awake(Condition::kConcat)->forward(z, torch::tensor({0, 5}), batch).sizes(), z.sizes());
}

TEST(Denoiser, ReadsItsConditionAsItsModeSays) {
  torch::NoGradGuard no_grad;
  const torch::Tensor z = Random({1, 3, 8, 8}, 8), t = torch::tensor({3}, torch::kInt64);
  const ConditionSlots a = PackSlots(Random({2, 3, 8, 8}, 9), torch::ones({2, 1, 8, 8}), 2);
  const ConditionSlots b = PackSlots(Random({2, 3, 8, 8}, 10), torch::ones({2, 1, 8, 8}), 2);
  DenoiserNet concat = Awake(Condition::kConcat), add = Awake(Condition::kAdd),
              none = Awake(Condition::kNone);
  EXPECT_FALSE(torch::allclose(concat->forward(z, t, a), concat->forward(z, t, b)));
  EXPECT_FALSE(torch::allclose(add->forward(z, t, a), add->forward(z, t, b)));
  EXPECT_TRUE(torch::equal(none->forward(z, t, a), none->forward(z, t, b)));
  // "add": z_t plus the mean of the present slots' latents, so a condition whose mean is zero
  // is no condition.
  const torch::Tensor mean = (a.latents[0][0] + a.latents[0][1]) / 2;
  ConditionSlots centred = a;
  centred.latents = a.latents - mean.unsqueeze(0).unsqueeze(0);
  EXPECT_TRUE(torch::allclose(add->forward(z - mean.unsqueeze(0), t, a),
                              add->forward(z, t, centred), 1e-5, 1e-6));
  // The time step matters.
  EXPECT_FALSE(torch::allclose(concat->forward(z, t, a), concat->forward(z, t + 100, a)));
}

TEST(Denoiser, RefusesConditionsOfAnotherShapeOrNonFinite) {
  torch::NoGradGuard no_grad;
  DenoiserNet net = Awake(Condition::kConcat);
  const torch::Tensor z = Random({1, 3, 8, 8}, 11), t = torch::tensor({3}, torch::kInt64);
  const ConditionSlots three = PackSlots(Random({2, 3, 8, 8}, 12), torch::ones({2, 1, 8, 8}), 3);
  EXPECT_THROW(net->forward(z, t, three), Error);
  ConditionSlots bad = PackSlots(Random({2, 3, 8, 8}, 12), torch::ones({2, 1, 8, 8}), 2);
  bad.latents[0][1][0][2][2] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(net->forward(z, t, bad), Error);
  EXPECT_THROW(net->forward(z, torch::tensor({1, 2}), bad), Error);  // two steps, one sample
}

TcmConfig SmallTcm() {
  TcmConfig c;
  c.compression_rate = 8;  // 16 channels → 2
  c.slots = 3;
  c.width = 8;
  c.timesteps = 100;
  c.start_step = 30;
  return c;
}

// SmallTcm() decoding as `decode` says, in eval mode.
TcmLayers EvalTcm(const std::string& decode) {
  TcmConfig c = SmallTcm();
  c.decode = decode;
  TcmLayers tcm(16, c);
  tcm->eval();
  return tcm;
}

// Two agents that see every cell, and their mean as the base.
struct TwoAgents {
  explicit TwoAgents(std::uint64_t seed)
      : stacked(torch::relu(Random({2, 16, 12, 12}, seed))),
        maps(stacked.unbind(0)),
        masks(torch::ones({2, 1, 12, 12}).unbind(0)),
        base(stacked.mean(0)) {}
  torch::Tensor stacked;
  std::vector<torch::Tensor> maps, masks;
  torch::Tensor base;
};

// The condition encodes each agent's map on its own: the same latents as one batch of them (the
// codec in eval mode normalises with its running statistics, so batching changes nothing but
// the order of float sums), and a list of masks that does not match is refused.
TEST(TcmLayers, TheConditionEncodesEachMapAsABatchOfThemWould) {
  torch::NoGradGuard no_grad;
  TcmLayers tcm(16, SmallTcm());
  tcm->eval();
  const torch::Tensor stacked = torch::relu(Random({3, 16, 12, 12}, 21));
  torch::Tensor masks = torch::ones({3, 1, 12, 12});
  masks[2].slice(2, 0, 6).zero_();
  const ConditionSlots listed = tcm->MakeCondition(stacked.unbind(0), masks.unbind(0));
  const ConditionSlots batched = PackSlots(tcm->codec()->Encode(stacked), masks, SmallTcm().slots);
  EXPECT_TRUE(torch::allclose(listed.latents, batched.latents, 1e-5, 1e-5));
  EXPECT_TRUE(torch::equal(listed.masks, batched.masks));
  EXPECT_THROW(tcm->MakeCondition(stacked.unbind(0), masks.slice(0, 0, 2).unbind(0)), Error);
  EXPECT_THROW(tcm->MakeCondition({}, {}), Error);
}

TEST(TcmLayers, FuseIsDeterministicAndFallsBackOnANonFiniteSample) {
  torch::NoGradGuard no_grad;
  TcmLayers tcm(16, SmallTcm());
  tcm->eval();
  const TwoAgents scene(13);
  const torch::Tensor& base = scene.base;
  const std::vector<torch::Tensor>&maps = scene.maps, &masks = scene.masks;
  const torch::Tensor a = tcm->Fuse(base, maps, masks, 1), b = tcm->Fuse(base, maps, masks, 1);
  EXPECT_EQ(a.sizes(), base.sizes());
  EXPECT_TRUE(torch::equal(a, b));
  EXPECT_FALSE(torch::equal(a, tcm->Fuse(base, maps, masks, 2)));  // the start noise's seed
  EXPECT_EQ(tcm->fallbacks(), 0);
  for (auto& p : tcm->denoiser()->named_parameters()) {
    if (p.key().rfind("out.", 0) == 0) p.value().fill_(std::numeric_limits<float>::infinity());
  }
  EXPECT_TRUE(torch::equal(tcm->Fuse(base, maps, masks, 1), base));
  EXPECT_EQ(tcm->fallbacks(), 1);
}

// SampleLatent is what Fuse decodes: E(base), and from it the sample. An untrained denoiser
// predicts no noise, so one DDIM step from t_start lands on x_t / sqrt(ᾱ) = E(base) +
// sqrt((1 − ᾱ) / ᾱ) n, n the start noise of the seed.
TEST(TcmLayers, SampleLatentIsWhatFuseDecodes) {
  torch::NoGradGuard no_grad;
  TcmLayers tcm = EvalTcm("residual");
  const TwoAgents scene(41);
  const torch::Tensor& base = scene.base;
  const std::vector<torch::Tensor>&maps = scene.maps, &masks = scene.masks;
  const TcmLayersImpl::Sampled s = tcm->SampleLatent(base, maps, masks, 7);
  EXPECT_TRUE(torch::equal(s.z_base, tcm->codec()->Encode(base.unsqueeze(0))));
  const torch::Tensor n = Random(s.z_base.sizes().vec(), 7);  // Fuse's start noise of seed 7
  const double a = tcm->schedule().alpha_bar(tcm->config().start_step);
  EXPECT_TRUE(torch::allclose(s.z0, s.z_base + std::sqrt((1.0 - a) / a) * n, 1e-5, 1e-4));
  EXPECT_TRUE(torch::equal(tcm->Fuse(base, maps, masks, 7),
                           tcm->Decode(s.z0, base.unsqueeze(0), s.z_base)[0]));
  // From the base's weights (the run's path), E(base) up to the order of float sums.
  const torch::Tensor halves = torch::full({2, 12, 12}, 0.5);
  const TcmLayersImpl::Sampled w = tcm->SampleLatent(base, maps, masks, 7, {}, halves);
  EXPECT_TRUE(torch::allclose(w.z_base, s.z_base, 1e-4, 1e-4));
  EXPECT_TRUE(torch::allclose(w.z0, s.z0, 1e-4, 1e-4));
  EXPECT_TRUE(torch::equal(tcm->Fuse(base, maps, masks, 7, {}, halves),
                           tcm->Decode(w.z0, base.unsqueeze(0), w.z_base)[0]));
}

// Given the base's per-cell weights, Fuse starts E(base) from the agents' first-layer
// projections (linear in the map, and the weights sum to 1): the same fused map as encoding the
// base itself, up to the order of float sums; weights of another shape, not summing to 1 or
// negative are refused, and non-finite ones take the pass over the base.
TEST(TcmLayers, FuseFromTheBaseWeightsIsFuseFromTheBase) {
  torch::NoGradGuard no_grad;
  TcmLayers tcm = EvalTcm("residual");
  const torch::Tensor stacked = torch::relu(Random({3, 16, 12, 12}, 31));
  torch::Tensor masks = torch::ones({3, 1, 12, 12});
  masks[2].slice(2, 0, 6).zero_();
  const torch::Tensor scores = Random({3, 12, 12}, 32).masked_fill(masks.squeeze(1) < 0.5, -1e9);
  const torch::Tensor weights = torch::softmax(scores, 0);
  const torch::Tensor base = (stacked * weights.unsqueeze(1)).sum(0);
  const std::vector<torch::Tensor> maps = stacked.unbind(0), mask_list = masks.unbind(0);
  const torch::Tensor encoded = tcm->Fuse(base, maps, mask_list, 1);
  const torch::Tensor projected = tcm->Fuse(base, maps, mask_list, 1, {}, weights);
  EXPECT_TRUE(torch::allclose(projected, encoded, 1e-4, 1e-4));
  // Weights that do not make the base give another map: the projection path is taken.
  const torch::Tensor uniform = torch::full({3, 12, 12}, 1.0 / 3.0);
  EXPECT_FALSE(
      torch::allclose(tcm->Fuse(base, maps, mask_list, 1, {}, uniform), encoded, 1e-3, 1e-3));
  EXPECT_THROW(tcm->Fuse(base, maps, mask_list, 1, {}, weights.slice(0, 0, 2)), Error);
  const auto error_of = [&](const torch::Tensor& w) -> std::string {
    try {
      tcm->Fuse(base, maps, mask_list, 1, {}, w);
    } catch (const Error& e) {
      return e.what();
    }
    return "accepted";
  };
  EXPECT_NE(error_of(2 * weights).find("must sum to 1 per cell (off by up to 1"),
            std::string::npos);
  torch::Tensor negative = weights.clone();
  negative[1][0][0] += negative[0][0][0] + 0.5;  // the cell still sums to 1
  negative[0][0][0] = -0.5;
  EXPECT_NE(error_of(negative).find("must be >= 0 (least -0.5)"), std::string::npos)
      << error_of(negative);
  torch::Tensor nan = weights.clone();
  nan[2][5][5] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_TRUE(torch::equal(tcm->Fuse(base, maps, mask_list, 1, {}, nan), encoded));
  // With a latent message among the agents its map is not projected: E(base) is a pass of its
  // own whatever the weights say, and weights of another shape are refused all the same.
  std::vector<torch::Tensor> latents(3);
  latents[1] = tcm->codec()->Encode(stacked[1].unsqueeze(0))[0];
  EXPECT_TRUE(torch::equal(tcm->Fuse(base, maps, mask_list, 1, latents, uniform),
                           tcm->Fuse(base, maps, mask_list, 1, latents)));
  EXPECT_THROW(tcm->Fuse(base, maps, mask_list, 1, latents, weights.slice(0, 0, 2)), Error);
}

// Residual decoding hands the base back where the sampler changed nothing, and adds exactly the
// decoded change elsewhere; full decoding is the decoder alone.
TEST(TcmLayers, ResidualDecodeAddsTheDecodedChangeToTheBase) {
  torch::NoGradGuard no_grad;
  TcmLayers residual = EvalTcm("residual");
  const torch::Tensor base = torch::relu(Random({1, 16, 12, 12}, 21));
  const torch::Tensor z_base = residual->codec()->Encode(base);
  EXPECT_TRUE(torch::allclose(residual->Decode(z_base, base, z_base), base, 0, 1e-5));
  const torch::Tensor z = z_base + 0.5 * Random(z_base.sizes().vec(), 22);
  const torch::Tensor change = residual->codec()->Decode(z) - residual->codec()->Decode(z_base);
  EXPECT_TRUE(torch::allclose(residual->Decode(z, base, z_base), base + change, 0, 1e-5));
  EXPECT_GT(change.abs().max().item<double>(), 1e-3);  // the change is not nothing
  TcmLayers full = EvalTcm("full");
  EXPECT_TRUE(torch::equal(full->Decode(z, base, z_base), full->codec()->Decode(z)));
  TcmConfig c = SmallTcm();
  c.decode = "partial";
  EXPECT_THROW(TcmLayers(16, c), Error);
}

TEST(TcmLayers, SamplingSettingsAreCheckedByName) {
  TcmLayers tcm(16, SmallTcm());
  TcmConfig c = SmallTcm();
  c.sampler = "euler";
  try {
    tcm->SetSampling(c);
    FAIL() << "an unknown sampler was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tcm.sampler"), std::string::npos) << e.what();
  }
  c = SmallTcm();
  c.sampling_steps = 32;  // more than start_step + 1
  EXPECT_THROW(tcm->SetSampling(c), Error);
  c = SmallTcm();
  c.compression_rate = 5;
  EXPECT_THROW(TcmLayers(16, c), Error);
  c.sampler = "ddpm", c.sampling_steps = 4, c.compression_rate = 8;
  tcm->SetSampling(c);
  EXPECT_EQ(tcm->config().sampler, "ddpm");
}

TEST(TcmConfig, NoisedFromIsTargetOrBase) {
  TcmConfig c = SmallTcm();
  c.noised_from = "base";
  c.Validate("test", 16);
  c.noised_from = "truth";
  try {
    c.Validate("test", 16);
    FAIL() << "an unknown noised_from was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("noised_from"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace codiff::pipeline::tcm
