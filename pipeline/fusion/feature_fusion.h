#pragma once
// Fusion of BEV feature maps already warped into the ego's frame (pipeline/fusion/warp.h)
// across agents — the cores of the baselines of the paper's table:
//
//   MaxFusion        F-Cooper (Chen et al.): the element-wise maximum over the agents that see
//                    the cell.
//   AttentionFusion  AttFuse (OpenCOOD's AttFusion, Xu et al.): per cell, scaled dot-product
//                    self-attention over the agents' feature vectors, x as query, key and value,
//                    and the ego's output row kept.
//   V2VNet           (Wang et al.) learnt message passing with a convolutional GRU;
//   V2X-ViT          (Xu et al.) heterogeneous multi-agent attention, multi-scale window
//                    attention and a delay-aware encoding of each message's age; the layers of
//                    both are attached to the detector they were trained with
//                    (pipeline/fusion/fusion_layers.h).
//
//   CoAlign's fusion (Lu et al., "Robust Collaborative 3D Object Detection in Presence of Pose
//                    Errors"): the element-wise maximum at every scale of the backbone, before
//                    the neck (FuseAgentScales), where F-Cooper fuses the neck's output once.
//
// Each method is one FeatureMethod entry (its traits and its fusion); FuseAgents and
// FuseAgentScales find it by name, once per call: run time (intermediate.h) and training
// (training.h) both fuse through them.
//
// Agents come ego first; a cell's mask says whether the agent's grid covers it (the ego always
// does), and an agent that does not see a cell takes no part in it. Internal to the fusion
// module and its tests: it speaks torch.

#include <torch/torch.h>

#include <string>
#include <utility>
#include <vector>

#include "pipeline/detector/network.h"
#include "pipeline/fusion/fusion_layers.h"
#include "pipeline/fusion/warp.h"

namespace codiff::pipeline::fusion {

/// One agent's map in the ego's frame.
struct AgentMap {
  torch::Tensor features;       ///< [C, ny, nx]
  torch::Tensor mask;           ///< [1, ny, nx]: 1 where the agent sees the cell (ego: all ones)
  bool infrastructure = false;  ///< a roadside unit (V2X-ViT's agent types)
  double delay_s = 0.0;         ///< the message's age at fusion (V2X-ViT's delay encoding)
  /// [c, ny, nx], masked: the warped latent when the agent sent one (LevelAgents::AddLatent;
  /// `features` is then its decoding), else undefined.
  torch::Tensor latent = {};
  /// [1, ny, nx]: 1 where the agent's own sweep observed the cell (ObservedCells, warped), 0 in
  /// its shadows; undefined when its message does not say (then it counts as observing what
  /// `mask` covers). Only AttentionFusion's `observed_only` reads it.
  torch::Tensor observed = {};
  /// With `observed_only`: the agent takes part wherever it sees, observed or not, and its
  /// observations leave no other agent out (a sender whose pose no aligner confirmed: where it
  /// believes it looked is no evidence of where it looked). `observed` is then unused.
  bool unchecked = false;
};

/// The cells of the head's grid where a sweep (points in G, metres; z above the road) put a
/// point between grid.z_min and grid.z_max, widened by kObservedMargin cells each way:
/// [1, head_ny, head_nx] of 0 and 1. A cell no beam of the agent reached — a shadow behind an
/// object, beyond its range — stays 0, and its map there says nothing about what is in it. The
/// margin (1.6 m at 0.8 m cells) keeps a vehicle the agent sees observed over its far side, which
/// its own body hides: one cell gave the heads a patchwork of two agents' views of such a car
/// (docs/tcm.md, "Base fusion over the observing agents").
inline constexpr int kObservedMargin = 2;
torch::Tensor ObservedCells(const DetectorConfig& config, const std::vector<float>& x,
                            const std::vector<float>& y, const std::vector<float>& z);

/// The agents of one fusion level by level, the ego first: one level for the neck's map, or
/// Encode()'s block i at level i (2^i head cells per cell) for a multi-scale method. Run time
/// and training both place their maps through it.
class LevelAgents {
 public:
  /// `ego`: the ego's map of each level; it sees every cell. `observed` (optional): the ego's
  /// ObservedCells, given to the neck's level (level 0).
  LevelAgents(const DetectorConfig& config, const std::vector<torch::Tensor>& ego,
              bool infrastructure, const torch::Tensor& observed = {});
  /// A sender's maps (one per level, in its own G) warped into the ego's frame with X_e_s, and
  /// its ObservedCells (optional, of its own G) warped with them to level 0 (bilinear, then
  /// rounded up: a cell partly observed counts as observed); `unchecked` (AgentMap::unchecked)
  /// is set on level 0, as `observed`.
  void Add(const std::vector<torch::Tensor>& maps, const calib::Pose2d& X_e_s, bool infrastructure,
           double delay_s, const torch::Tensor& observed = {}, bool unchecked = false);
  /// A sender's latent [c, ny, nx] (LatentMessage) warped into the ego's frame with X_e_s and
  /// decoded there by `codec`: its map D(warped latent), zero where the sender sees nothing,
  /// and the warped latent. The neck's level only. @throws codiff::Error for several levels.
  void AddLatent(const torch::Tensor& latent, tcm::LatentCodec codec, const calib::Pose2d& X_e_s,
                 bool infrastructure, double delay_s, const torch::Tensor& observed = {},
                 bool unchecked = false);
  const std::vector<std::vector<AgentMap>>& levels() const { return agents_; }

 private:
  std::vector<FeatureGrid> grids_;
  std::vector<std::vector<AgentMap>> agents_;
};

/// A training sample's agents level by level: its own maps `own` (with gradients, as given) and
/// its senders' (DetectorSample::senders), each encoded by `detector` in eval mode without
/// gradients, as at run time, and warped with the believed pose (unchecked where the sample did
/// not place it as an aligner would, Sender::pose_confirmed); with `truth`, each sender's
/// sweep of tick t with its true pose instead (Sender::truth; @throws codiff::Error where a
/// sample lacks them). The network's training mode is kept. With `encoded` (the sample's row
/// of net::SenderMaps, training end to end), each sender's maps are those instead of a frozen
/// pass, and a sender without maps is left out as one without pillars is (@throws codiff::Error
/// with `truth`, or when `encoded` does not hold one entry per sender).
LevelAgents SampleAgents(const Detector& detector, const std::vector<torch::Tensor>& own,
                         const DetectorSample& sample, bool scales, bool truth = false,
                         const std::vector<std::vector<torch::Tensor>>* encoded = nullptr);

/// The agents stacked as the learnt layers take them: maps [N, C, ny, nx], masks [N, 1, ny, nx],
/// and per agent its type and its message's age. @throws codiff::Error as MaxFusion.
struct StackedAgents {
  torch::Tensor maps, masks;
  std::vector<bool> infrastructure;
  std::vector<double> delay_s;
};
StackedAgents Stack(const std::vector<AgentMap>& agents);

/// F-Cooper: max over the agents that see each cell, [C, ny, nx]. Both fusions: @throws
/// codiff::Error if there is no agent or the shapes differ.
torch::Tensor MaxFusion(const std::vector<AgentMap>& agents);

/// AttFuse: per cell, softmax(x_ego · x_j / sqrt(C)) over the agents j that see it, then the
/// weighted sum of their x_j, [C, ny, nx]. With `observed_only`, over the agents whose sweep
/// observed the cell (AgentMap::observed; the ego too may be left out), or over all that see it
/// where none observed it: a cell only a partner observed gets that partner's features whole,
/// not averaged with the others' "nothing here". An `unchecked` agent joins every cell it sees
/// and counts as no one's observation.
torch::Tensor AttentionFusion(const std::vector<AgentMap>& agents, bool observed_only = false);

/// AttentionFusion in two parts: the softmax weights [N, ny, nx] (0 where an agent takes no
/// part, summing to 1 per cell), and the per-cell weighted sum of the agents' features.
torch::Tensor AttentionWeights(const std::vector<AgentMap>& agents, bool observed_only = false);
/// @throws codiff::Error for weights of another shape than [agents.size(), ny, nx].
torch::Tensor WeightedSum(const std::vector<AgentMap>& agents, const torch::Tensor& weights);

/// What the TCM's "meta" condition reads of the agents: each one's delay, whether its pose is
/// confirmed (not `unchecked`) and its observed cells.
tcm::AgentMeta MetaOf(const std::vector<AgentMap>& agents);

/// The TCM's base fusion (CoDiff's codiff, codiff-latent, codiff-base): AttFuse over every
/// agent that sees a cell (config.base "all") or over those that observed it ("observed").
torch::Tensor TcmBase(const std::vector<AgentMap>& agents, const tcm::TcmConfig& config);
/// TcmBase's AttentionWeights: TcmBase = WeightedSum(agents, TcmBaseWeights(agents, config)).
torch::Tensor TcmBaseWeights(const std::vector<AgentMap>& agents, const tcm::TcmConfig& config);

/// A feature-fusion method: what its weights carry, what it fuses and how. The table of them
/// (FeatureMethods) is the one place a method's name decides anything in this module, and the
/// one list of the feature methods: the cooperative registry's entries for them are made from it
/// (FeatureMethodListings, intermediate.h).
struct FeatureMethod {
  enum class Layers { kNone, kV2VNet, kV2XViT, kTcm };
  const char* name;
  Layers layers;      ///< the learnt layers its weights must carry (MethodLayers)
  bool fuses_scales;  ///< every backbone scale before the neck (CoAlign's), not the neck's map
  bool samples_tcm;   ///< the TCM's sampler over the base fusion (codiff, codiff-latent)
  bool sends_latent;  ///< senders send the TCM codec's latent, not their map (codiff-latent)
  /// The neck-level fusion [C, ny, nx] (null for a method that fuses scales).
  torch::Tensor (*fuse)(const std::vector<AgentMap>& agents, const MethodLayers& layers);
  /// The method whose weights it runs on, "" for its own (an ablation, or fcooper-mc on
  /// fcooper's).
  const char* weights_of;
  /// Each delayed sender's map has its moving objects moved to now before the fusion.
  bool compensates_motion;
  const char* summary;  ///< one line for the registry (pipeline/cooperative/methods.h)
};

/// Every feature-fusion method, in IntermediateMethods()'s order.
const std::vector<FeatureMethod>& FeatureMethods();
/// The entry named `method`, or null.
const FeatureMethod* FindFeatureMethod(const std::string& method);

/// The entry of `method`. @throws codiff::Error, starting with `who`, for a method the table
/// does not hold (listing those it does) or whose layers `layers` lacks (weights not trained
/// for it).
const FeatureMethod& CheckMethod(const std::string& who, const std::string& method,
                                 const MethodLayers& layers);

/// The fused maps of a multi-scale method, one per scale: `per_scale[i]` holds the agents' maps
/// of scale i (Encode()'s block i, warped on that scale's grid). @throws codiff::Error as
/// CheckMethod, or for a method that does not fuse scales.
std::vector<torch::Tensor> FuseAgentScales(const std::string& method,
                                           const std::vector<std::vector<AgentMap>>& per_scale,
                                           const MethodLayers& layers);

/// The fused map [C, ny, nx] of `method` (not a multi-scale one); v2vnet, v2xvit and the TCM's
/// methods run `layers`. @throws codiff::Error as CheckMethod.
torch::Tensor FuseAgents(const std::string& method, const std::vector<AgentMap>& agents,
                         const MethodLayers& layers);

}  // namespace codiff::pipeline::fusion
