#pragma once
// The networks of the Time Calibration Module (CoDiff, Huang et al., §TCM), sized for a CPU, and
// the fusion they perform. Internal to the detector's network and the TCM's trainer: it speaks
// torch.
//
//   LatentCodec       perception compression over the channel dimension: F [B, C, H, W] →
//                     z [B, C / τ, H, W] → F̃. Encoder 1×1 conv C → 32, BN, ReLU, 3×3 conv
//                     32 → c, then a batch norm without affine parameters, so that latents come
//                     out near N(0, 1) per channel, the scale the diffusion's noise assumes (the
//                     role of Rombach et al.'s latent scale factor). Decoder 3×3 conv c → 32, BN,
//                     ReLU, 1×1 conv 32 → C, ReLU (the backbone's maps are ReLU outputs).
//   DenoiserNet       ε_θ(z_t, t, y_cond): a UNet over the latent grid. Its input is z_t and,
//                     with the "concat" condition, every slot's latent and mask on the channels;
//                     with "add", z_t plus the mask-weighted mean of the slots' latents; with
//                     "none", z_t alone. Stem 3×3 stride 2 to width w (H/2), a residual block,
//                     down to 2w (H/4), a residual block, up with skips (2w over the block and its
//                     input, then w at H/2 over the stem's block), and a 3×3 output conv at H over
//                     the upsampled features and the input (started at zero). Residual blocks:
//                     GroupNorm, SiLU, 3×3 conv, + a projection of the time embedding (sinusoid of
//                     t, two-layer MLP), GroupNorm, SiLU, 3×3 conv, 1×1 skip where the width
//                     changes. With TcmConfig::attention, self-attention over the H/4 cells
//                     after the lowest block.
//   TcmLayers         both, the schedule, and TcmLayers::Fuse: the run-time sampling.
//
// L_cmp = KL(N(F, I) ‖ N(F̃, I)) = ½ ‖F − F̃‖²: a feature map read as the mean of a unit
// Gaussian per element (CompressionLoss, per element). A per-cell softmax over channels would
// be blind to a per-cell offset (F̃ = F + c costs nothing); this reading is not.

#include <torch/torch.h>

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/tcm/diffusion.h"
#include "pipeline/tcm/tcm_config.h"

namespace codiff::pipeline::tcm {

/// ½ (F − F̃)² averaged over elements: KL(N(F, I) ‖ N(F̃, I)) / numel. @throws codiff::Error for
/// tensors of different shapes.
torch::Tensor CompressionLoss(const torch::Tensor& features, const torch::Tensor& reconstructed);

class LatentCodecImpl : public torch::nn::Module {
 public:
  LatentCodecImpl(int channels, int latent);
  torch::Tensor Encode(const torch::Tensor& features);  ///< [B, C, H, W] → [B, c, H, W]
  /// Encode in two parts: Project, the first layer (a 1×1 convolution, affine per cell) to
  /// [B, 32, H, W], and EncodeProjected, the rest. Encode(F) = EncodeProjected(Project(F)).
  torch::Tensor Project(const torch::Tensor& features);
  torch::Tensor EncodeProjected(const torch::Tensor& projected);
  torch::Tensor Decode(const torch::Tensor& latent);  ///< [B, c, H, W] → [B, C, H, W]
  int channels() const { return channels_; }
  int latent() const { return latent_; }

 private:
  int channels_, latent_;
  torch::nn::Sequential encoder_{nullptr}, decoder_{nullptr};
};
TORCH_MODULE(LatentCodec);

enum class Condition { kNone, kAdd, kConcat, kMeta };
/// "none", "add", "concat", "meta". @throws codiff::Error starting with `who` otherwise.
Condition ParseCondition(const std::string& name, const std::string& who);

/// The condition of a batch: `latents` [B, S, c, H, W] (zero in empty slots), `masks`
/// [B, S, 1, H, W] (1 where the slot's agent sees the cell) and, for the "meta" condition,
/// `extras` [B, S, kMetaPlanes, H, W] (AgentMeta's planes, masked; undefined otherwise).
struct ConditionSlots {
  torch::Tensor latents, masks;
  torch::Tensor extras = {};
};

/// What the "meta" condition reads of each agent beside its latent and mask, the ego first:
/// the message's age (s; the ego's 0), whether its pose is confirmed (by an aligner, or in
/// training placed as one would; the ego's is), and the cells its own sweep observed ([1, H, W];
/// undefined: every cell its mask covers). Empty vectors: every agent of age 0, confirmed.
struct AgentMeta {
  std::vector<double> delay_s;
  std::vector<bool> confirmed;
  std::vector<torch::Tensor> observed;
};
/// The planes per slot: age / kMetaAgeScale, confirmed, observed.
inline constexpr int kMetaPlanes = 3;
inline constexpr double kMetaAgeScale = 0.3;  ///< s: the study's longest delay reads 1

/// One sample's slots from its agents' latents [N, c, H, W] and masks [N, 1, H, W], the ego
/// first: the first min(N, slots) agents fill slots 0.., the rest are zero with a zero mask.
/// `extras` (optional, [N, kMetaPlanes, H, W]) fill ConditionSlots::extras alike. Returned
/// with a batch dimension of 1. @throws codiff::Error on shapes that do not agree.
ConditionSlots PackSlots(const torch::Tensor& latents, const torch::Tensor& masks, int slots,
                         const torch::Tensor& extras = {});

/// The AgentMeta planes [N, kMetaPlanes, H, W] of agents with masks [N, 1, H, W].
/// @throws codiff::Error for vectors of another length than N or observed cells of another
/// shape than the masks'.
torch::Tensor MetaPlanes(const AgentMeta& meta, const torch::Tensor& masks);

/// Sinusoidal embedding of the steps t [B] (int64 or float): [B, dim], half sines, half cosines
/// at frequencies 10000^(−i / (dim / 2)).
torch::Tensor TimestepEmbedding(const torch::Tensor& t, int dim);

class ResidualBlockImpl : public torch::nn::Module {
 public:
  ResidualBlockImpl(int in, int out, int embedding);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& embedding);

 private:
  torch::nn::GroupNorm norm1_{nullptr}, norm2_{nullptr};
  torch::nn::Conv2d conv1_{nullptr}, conv2_{nullptr}, skip_{nullptr};
  torch::nn::Linear time_{nullptr};
};
TORCH_MODULE(ResidualBlock);

/// Self-attention over the cells of a map (GroupNorm, one head of 1×1 query, key and value
/// projections, softmax(q kᵀ / √C) v, a 1×1 output projection started at zero, residual): the
/// denoiser's view across its whole grid at the lowest resolution.
class CellAttentionImpl : public torch::nn::Module {
 public:
  explicit CellAttentionImpl(int channels);
  torch::Tensor forward(const torch::Tensor& x);

 private:
  torch::nn::GroupNorm norm_{nullptr};
  torch::nn::Conv2d qkv_{nullptr}, out_{nullptr};
};
TORCH_MODULE(CellAttention);

class DenoiserNetImpl : public torch::nn::Module {
 public:
  /// `attention`: a CellAttention after the lowest level's residual block (TcmConfig::attention).
  DenoiserNetImpl(int latent, int slots, Condition condition, int width, bool attention = false);
  /// ε̂ [B, c, H, W] for z_t [B, c, H, W] at steps t [B] under `condition` (ConditionSlots of
  /// `slots` slots of `latent` channels; ignored with Condition::kNone). H and W: any size (odd
  /// sizes are padded to a multiple of 4 and cropped back). @throws codiff::Error on shapes
  /// that do not agree or non-finite condition values.
  torch::Tensor forward(const torch::Tensor& z_t, const torch::Tensor& t,
                        const ConditionSlots& condition);
  Condition condition() const { return condition_; }
  int slots() const { return slots_; }

 private:
  int latent_, slots_, width_;
  Condition condition_;
  torch::nn::Sequential time_mlp_{nullptr};
  torch::nn::Conv2d stem_{nullptr}, down_{nullptr}, up_reduce_{nullptr}, out_{nullptr};
  ResidualBlock block1_{nullptr}, block2_{nullptr}, up_block2_{nullptr}, up_block1_{nullptr};
  CellAttention attention_{nullptr};
  torch::nn::GroupNorm out_norm_{nullptr};
};
TORCH_MODULE(DenoiserNet);

class TcmLayersImpl : public torch::nn::Module {
 public:
  /// `channels`: the feature map's. @throws codiff::Error for an invalid config.
  TcmLayersImpl(int channels, const TcmConfig& config);

  /// The TCM's fusion of one ego-frame: `base` [C, H, W] the base fusion of the agents' maps
  /// (AttFuse over them), `maps` [C, H, W] and `masks` [1, H, W] the agents' maps in the ego's
  /// frame, the ego first (a list: stacking them would copy every map). z = E(base) noised to
  /// t_start with noise seeded `seed`, k sampler steps under the agents' latents, decoded as
  /// config().decode says: [C, H, W]. A non-finite sample gives `base` back undecoded and counts
  /// in fallbacks(). `latents`, empty or one per agent: an agent's latent [c, H, W] where it
  /// came as one (undefined elsewhere), taken for the condition instead of encoding its map.
  /// `base_weights`, undefined or [N, H, W]: the base is Σ_j w_j maps_j with these weights
  /// summing to 1 per cell (AttFuse's); given, and every map encoded here (no agent sent its
  /// latent), E(base) starts from the agents' projections (LatentCodec::Project, linear)
  /// instead of a pass over the base. Finite weights are checked to sum to 1 per cell (within
  /// 1e-3: the projection rests on it) and to be ≥ 0 (AttFuse's are), not to make `base` (that
  /// would cost the pass they save); non-finite ones take the pass, and so the fallback.
  /// @throws codiff::Error for lists of different lengths or shapes, or finite weights that do
  /// not sum to 1 or are negative.
  /// `meta`: what the "meta" condition reads of the agents (null: ages 0, confirmed, observing
  /// what they see).
  torch::Tensor Fuse(const torch::Tensor& base, torch::TensorList maps, torch::TensorList masks,
                     std::uint64_t seed, torch::TensorList latents = {},
                     const torch::Tensor& base_weights = {}, const AgentMeta* meta = nullptr);

  /// What Fuse samples before it decodes (the same arguments): the sampled latent ẑ0 and the
  /// base's latent z = E(base) it started from, each [1, c, H, W]. ẑ0 is not checked.
  struct Sampled {
    torch::Tensor z0, z_base;
  };
  Sampled SampleLatent(const torch::Tensor& base, torch::TensorList maps, torch::TensorList masks,
                       std::uint64_t seed, torch::TensorList latents = {},
                       const torch::Tensor& base_weights = {}, const AgentMeta* meta = nullptr);

  /// The clean latent sampled from z_base [B, c, H, W] under `condition` (config().process):
  /// DDPM / DDIM from z_base noised to t_start, k bridge steps from z_base, or the regressor's
  /// one call. Seeded as Fuse.
  torch::Tensor SampleFrom(const torch::Tensor& z_base, const ConditionSlots& condition,
                           std::uint64_t seed);

  /// The x0-predicting networks' estimate (process bridge or regressor): x_s + the UNet's
  /// output at bridge time s (embedded as s · timesteps).
  torch::Tensor PredictBridgeClean(const torch::Tensor& x_s, const torch::Tensor& s,
                                   const ConditionSlots& condition);

  /// The fused maps [B, C, H, W] of sampled latents `z` (config().decode): D(z), or
  /// base + D(z) − D(E(base)) with `z_base` = E(base).
  torch::Tensor Decode(const torch::Tensor& z, const torch::Tensor& base,
                       const torch::Tensor& z_base);

  /// The condition of one ego-frame's agents (maps, masks and latents as Fuse takes them): their
  /// latents, each map without one encoded on its own, masked.
  ConditionSlots MakeCondition(torch::TensorList maps, torch::TensorList masks,
                               torch::TensorList latents = {}, const AgentMeta* meta = nullptr);

  LatentCodec codec() const { return codec_; }
  DenoiserNet denoiser() const { return denoiser_; }
  const NoiseSchedule& schedule() const { return schedule_; }
  const TcmConfig& config() const { return config_; }
  /// Run-time settings (sampler, steps, start) other than the weights were trained with.
  /// @throws codiff::Error as TcmConfig::Validate.
  void SetSampling(const TcmConfig& config);
  std::int64_t fallbacks() const { return fallbacks_.load(); }

 private:
  /// MakeCondition; with `projected`, each map's projection (LatentCodec::Project) it encoded.
  ConditionSlots MakeCondition(torch::TensorList maps, torch::TensorList masks,
                               torch::TensorList latents, const AgentMeta* meta,
                               std::vector<torch::Tensor>* projected);

  TcmConfig config_;
  LatentCodec codec_{nullptr};
  DenoiserNet denoiser_{nullptr};
  NoiseSchedule schedule_;
  std::atomic<std::int64_t> fallbacks_{0};
};
TORCH_MODULE(TcmLayers);

/// The seed of the start noise at run time (TcmLayers::Fuse), the same every frame so that a
/// frame's boxes do not depend on what ran before it; stage 3 trains the heads under it.
inline constexpr std::uint64_t kRunTimeSeed = 0x434f444946ULL;

/// The module name of the TCM inside the detector's network ("tcm.*" keys).
inline constexpr const char* kTcmModule = "tcm";

}  // namespace codiff::pipeline::tcm
