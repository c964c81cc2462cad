#pragma once
// Intermediate (feature) fusion for the cooperative runner, torch-free: every agent runs the
// detector's encoder once on its own sweep (the frozen feature interface of
// pipeline/detector/detector.h), sends the map with its pose, and the ego warps each received map
// into its own ground frame with the pose it believes (received or calibrated; warp.h), fuses the
// maps cell by cell (feature_fusion.h) and runs the detector's heads over the fused map.
//
//   FeatureMap ego = EncodeAgent(detector, ego_sample);
//   std::vector<Detection> boxes =
//       IntermediateFusion(detector, "fcooper", {&ego, ego_pose}, {{&sender_map, sender_pose}});
//
// Methods: "fcooper" (element-wise max; "fcooper-mc" on motion-compensated maps, MoveObjects),
// "attfuse" (per-cell attention) and "coalign" (max at every backbone scale), without learnt
// fusion parameters, over the single-agent detector's
// weights or weights fine-tuned for them; "v2vnet" and "v2xvit" on weights trained for them
// (feature_fusion.h).

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/detector/detector.h"
#include "sim/world_state.h"

namespace codiff::pipeline::fusion {

/// One agent's BEV feature map in its ground frame G ([C, head_ny, head_nx], float32), or empty
/// when its sweep filled no pillar. Cheap to copy (shared, immutable).
class FeatureMap {
 public:
  FeatureMap() = default;
  bool empty() const { return impl_ == nullptr; }
  /// Channels of what it carries: the neck's map's, or its latent's (is_latent()).
  std::int64_t channels() const;
  /// Size of the message that carries the neck's map: float32, uncompressed (C × ny × nx × 32
  /// bits), or its latent (C / τ × ny × nx × 32 bits).
  std::int64_t bits() const;
  /// Whether it is a latent message (LatentMessage), which only codiff-latent fuses.
  bool is_latent() const;
  /// Size of the message that carries every backbone scale instead (a multi-scale method's).
  std::int64_t scale_bits() const;
  /// Whether it keeps every backbone scale (EncodeAgent's `scales`).
  bool has_scales() const;

  struct Impl;  ///< defined in feature_map_impl.h (torch)
  explicit FeatureMap(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  const Impl* impl() const { return impl_.get(); }

 private:
  std::shared_ptr<const Impl> impl_;
};

/// Adds to `detector` the freshly initialised layers of the method its config was trained for
/// (DetectorConfig::trained_for: V2VNet's, V2X-ViT's or the TCM's, fusion_layers.h; nothing for a
/// method without layers). Call it on a new detector before training it; LoadMethodWeights
/// calls it before reading a file.
void AttachMethodLayers(Detector* detector);

/// A new detector (seeded) with the layers of the method `config` is trained for attached.
Detector MakeMethodDetector(const DetectorConfig& config, std::uint64_t seed = 1);

/// A weights file of any method, with its layers: Detector::Load with AttachMethodLayers.
/// @throws codiff::Error as Detector::Load.
Detector LoadMethodWeights(const std::string& path);

/// Whether `method` fuses every backbone scale (CoAlign's multi-scale max) rather than the neck's
/// map: its messages carry the scales (EncodeAgent's `scales`).
bool FusesScales(const std::string& method);

/// Whether `method` runs CoDiff's TCM (codiff, codiff-latent and the ablation codiff-base): it
/// needs weights trained for codiff, which `codiff train tcm` makes stage by stage.
bool UsesTcm(const std::string& method);

/// The command that trains weights for `method` (a name weights are trained for,
/// DetectorConfig::trained_for): "codiff train tcm" for the TCM's methods, which it trains stage by
/// stage, else "codiff train fusion --method M". What a refusal of weights without a method's
/// layers tells the user to run.
std::string TrainingCommand(const std::string& method);

/// Whether `method` runs the TCM's sampler (codiff, codiff-latent; not the ablation codiff-base):
/// the methods run-time sampling settings (SetTcmSampling) apply to.
bool SamplesTcm(const std::string& method);

/// Whether `method`'s senders send the TCM codec's latent E(F) instead of their map
/// (codiff-latent): C / τ channels on the channel, decoded by the ego.
bool SendsLatent(const std::string& method);

/// The message codiff-latent's sender sends of `map`: the latent E(F) of `detector`'s TCM codec
/// (C / τ × ny × nx float32, the neck's map only). The ego warps the latent into its own frame
/// and decodes it there (LevelAgents::AddLatent): the warp moves C / τ channels instead of C,
/// and the warped latent is the TCM's condition as it is. A latent comes back as it is.
/// @throws codiff::Error for weights without a TCM.
FeatureMap LatentMessage(const Detector& detector, const FeatureMap& map);

/// The encoder (PFN, backbone, neck) of `detector` on one agent's sample (in its G); with
/// `scales`, the map also keeps every backbone scale (what a multi-scale method sends).
FeatureMap EncodeAgent(const Detector& detector, const DetectorSample& sample, bool scales = false);

/// What one forward pass of the detector gives an agent: the map it sends and its own boxes.
struct EncodedAgent {
  FeatureMap map;
  std::vector<Detection> boxes;  ///< in G, as Detector::DetectInGroundFrame(sample)
};
EncodedAgent EncodeAndDetect(const Detector& detector, const DetectorSample& sample,
                             bool scales = false);

/// A box of a sender's message (in the map's frame, at capture) and how far it moves by the time
/// the message is fused (m, in x and y).
struct ObjectMotion {
  Box3d box;
  Eigen::Vector2d shift = Eigen::Vector2d::Zero();
};

/// Feature-level motion compensation of a delayed map, as CoBEVFlow compensates with its flow
/// over regions of interest, here from box-level velocities (method "fcooper-mc"): for every
/// moving object, the cells of its box (grown by `margin_m` for the features a box's
/// neighbourhood carries) are cleared where it was and filled, where it is now, by reading the
/// map bilinearly at their position minus the shift; every other cell keeps its features, bit for
/// bit. A cleared cell reads zero, the least a ReLU map holds: max fusion takes the other
/// agents' features there. With `with_scales` every backbone scale of the map moves alike (for
/// a multi-scale method); without, the result holds the neck's map only.
FeatureMap MoveObjects(const FeatureMap& map, const std::vector<ObjectMotion>& motions,
                       const DetectorConfig& config, bool with_scales = false,
                       double margin_m = 0.4);

/// The map as a `nonfinite` attacker (sim/attacker.h) sends it: NaN in every channel of every
/// other cell.
FeatureMap WithNonFiniteCells(const FeatureMap& map);

/// Why a received map cannot be fused with the ego's `ego` map, or "" when it can: another
/// shape, or a non-finite value; with `latent_channels` > 0 the fusion expects latents of that
/// many channels on the ego's grid (codiff-latent), otherwise maps; a latent must also stay
/// within ±1e4 (the codec's are near N(0, 1); a larger one would decode to infinities).
/// @throws codiff::Error if `ego` itself is a latent.
std::string CheckReceivedMap(const FeatureMap& received, const FeatureMap& ego,
                             std::int64_t latent_channels = 0);

/// A received map and the pose the ego places it with (believed X_W_Lj of the sender), with what
/// the message says of its sender and age (V2X-ViT reads both). The ego's own map is placed with
/// its believed pose and age 0.
struct PlacedMap {
  const FeatureMap* map = nullptr;
  sim::PlanarPose pose;
  double delay_s = 0.0;         ///< now minus the capture time
  bool infrastructure = false;  ///< sent by a roadside unit
  /// Whether an aligner confirmed the pose, for the TCM's base "observed" (AttentionFusion's
  /// observed_only): a confirmed sender's observation mask is trusted; an unconfirmed one (aligner
  /// "none", a fallback, a calibration the defence refuted) takes part as in plain AttFuse
  /// wherever its map reaches and displaces no agent's view (AgentMap::unchecked). Ignored for
  /// the ego, whose view is always its own.
  bool pose_confirmed = true;
};

/// Run-time sampling of CoDiff's TCM on weights trained for "codiff": `sampler` "ddim" or
/// "ddpm", `steps` k, `start_step` t_start; negative or empty keeps what the weights say.
/// @throws codiff::Error naming the setting (tcm.sampler, tcm.sampling_steps, tcm.start_step)
/// or for weights without the TCM.
void SetTcmSampling(Detector* detector, const std::string& sampler, int steps, int start_step);
/// The TCM's base fusion for this run: "all" or "observed" (tcm::TcmConfig::base); empty keeps
/// what the weights say. @throws codiff::Error for weights without the TCM or another name.
void SetTcmBase(Detector* detector, const std::string& base);
/// The TCM's sampling as set: "ddim 1 step from t_start 250 of 1000", or "" without a TCM.
std::string DescribeTcmSampling(const Detector& detector);
/// Frames whose TCM sample was non-finite and fell back to the base fusion.
std::int64_t TcmFallbacks(const Detector& detector);

/// The method names IntermediateFusion accepts.
const std::vector<std::string>& IntermediateMethods();

/// A feature method as the cooperative method registry lists it (pipeline/cooperative/methods.h
/// makes its feature entries from these): the part of its FeatureMethod entry that needs no
/// torch.
struct FeatureMethodListing {
  std::string name;
  std::string summary;
  bool learnt =
      false;  ///< layers of its own (V2VNet's, V2X-ViT's, the TCM's): trained weights only
  std::string weights_of;           ///< the method whose weights it runs on; "" for its own
  bool compensates_motion = false;  ///< delayed senders' maps moved to now first (fcooper-mc)
};
/// Every feature method's, in IntermediateMethods()'s order.
std::vector<FeatureMethodListing> FeatureMethodListings();

/// The size of the message `method` sends for `map`: every scale for a multi-scale method, the
/// neck's map for the others; the TCM's methods add the sender's observation mask, 1 bit per
/// cell (its base fusion "observed" reads it).
std::int64_t MessageBits(const std::string& method, const FeatureMap& map);

/// The maps a feature method over the neck's map fuses, all on the ego's grid: the ego's own and
/// each received one that CheckReceivedMap accepts, warped into the ego's frame with the pose the
/// ego places it with (warp.h) exactly as IntermediateFusion warps them, with the cells each
/// covers and its age. What a feature method registered at run time is handed
/// (pipeline/cooperative/torchscript_method.h). Cheap to copy (shared, immutable).
class WarpedMaps {
 public:
  WarpedMaps() = default;
  /// No ego map to fuse with: its sweep filled no pillar.
  bool empty() const { return impl_ == nullptr; }
  /// The received maps warped (K); an empty or refused one is not.
  std::int64_t senders() const;

  struct Impl;  ///< defined in feature_map_impl.h (torch)
  explicit WarpedMaps(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  const Impl* impl() const { return impl_.get(); }

 private:
  std::shared_ptr<const Impl> impl_;
};

/// The ego's map and `others`' warped into its grid, as IntermediateFusion warps them for a
/// method over the neck's map (no scales, no latents): an empty map is skipped, and so is one
/// CheckReceivedMap refuses, its reason in `refused` as IntermediateFusion gives it. Empty when
/// the ego's map is. @throws codiff::Error for a null ego map.
WarpedMaps WarpMaps(const Detector& detector, const PlacedMap& ego,
                    const std::vector<PlacedMap>& others,
                    std::vector<std::string>* refused = nullptr);

/// Boxes in the ego's ground frame G from a map fused elsewhere (a FeatureMap of the neck's shape
/// on the ego's grid), by `detector`'s heads: IntermediateFusion's last step.
/// @throws codiff::Error for no map, a latent, or another grid than the heads'.
std::vector<Detection> DecodeFusedMap(const Detector& detector, const FeatureMap& fused);

/// Boxes in the ego's ground frame G from the ego's map and the received ones. Empty maps are
/// skipped, and so is a map CheckReceivedMap refuses: its reason goes to `refused` (one entry
/// per element of `others`, "" for the fused ones) when given. An empty ego map gives no boxes.
/// @throws codiff::Error for an unknown method or a null ego map.
std::vector<Detection> IntermediateFusion(const Detector& detector, const std::string& method,
                                          const PlacedMap& ego,
                                          const std::vector<PlacedMap>& others,
                                          std::vector<std::string>* refused = nullptr);

}  // namespace codiff::pipeline::fusion
