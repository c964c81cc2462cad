#pragma once
// The PointPillars network in libtorch: the detector module's torch side, for the modules that
// speak torch (feature fusion, the TCM, their training and benches); the rest of the project
// sees only detector.h and never parses <torch/torch.h>. The network knows nothing of fusion:
// a method's learnt layers are attached to it by name (Attach, pipeline/fusion/fusion_layers.h)
// so that they are saved, loaded and digested with it.
//
//   pillars [M points, 10] --PFN (linear, BN, ReLU, max per pillar)--> [P, C]
//   --scatter--> BEV canvas [B, C, ny, nx]
//   --backbone: blocks of 3x3 convs, each halving the resolution--> strides 2, 4, 8 (in pillars)
//   --upsample every block to stride 2, concatenate--> [B, blocks * U, ny/2, nx/2]
//   --1x1 heads--> per head cell: one heatmap logit per class group, the 8-float box code
//   (pipeline/detector/center_head.h) and 3 log variances (x, y in m², yaw in rad²).

#include <torch/torch.h>

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/detector/center_head.h"
#include "pipeline/detector/detector.h"
#include "pipeline/detector/detector_config.h"
#include "pipeline/detector/pillars.h"
#include "pipeline/detector/trainer.h"

namespace codiff::pipeline::net {

/// Network inputs for a batch: valid points only, each with the index of its pillar in the batch.
struct PillarTensors {
  torch::Tensor points;        ///< [M, 10] float
  torch::Tensor point_pillar;  ///< [M] int64: pillar index in 0..P-1
  torch::Tensor pillar_cell;   ///< [P] int64: b * (ny * nx) + iy * nx + ix
  std::int64_t batch = 0;
};

/// `cells`: nx * ny of the grid.
PillarTensors ToTensors(const std::vector<const PillarBatch*>& batches, std::int64_t cells);

struct HeadOutput {
  /// Encode()'s maps, one per backbone block, when forward() ran the encoder (not Heads alone).
  std::vector<torch::Tensor> scales;
  torch::Tensor features;  ///< [B, blocks * U, head_ny, head_nx]: the backbone's output
  torch::Tensor heatmap;   ///< [B, groups, head_ny, head_nx] logits
  torch::Tensor box;       ///< [B, kBoxCode, head_ny, head_nx]
  torch::Tensor log_var;   ///< [B, 3, head_ny, head_nx]: x, y (m²), yaw (rad²)
};

class PointPillarsNetImpl : public torch::nn::Module {
 public:
  explicit PointPillarsNetImpl(const DetectorConfig& config);
  /// Heads(Neck(Encode(input))): the single-agent detector.
  HeadOutput forward(const PillarTensors& input);
  /// PFN, scatter and the backbone blocks: one BEV map per block, [B, channels[i], ny / 2^(i+1),
  /// nx / 2^(i+1)] (strides 2, 4, 8 in pillars) — the scales a multi-scale fusion works on.
  std::vector<torch::Tensor> Encode(const PillarTensors& input);
  /// Every scale upsampled to the head's stride and concatenated: the frozen feature map
  /// [B, blocks * U, head_ny, head_nx].
  torch::Tensor Neck(const std::vector<torch::Tensor>& scales);
  /// The 1×1 heads over a feature map of the Neck's shape (one agent's, or a fused one).
  HeadOutput Heads(const torch::Tensor& features);
  /// Adds a cooperative method's layers under `name` (after the heads, so "name.*" keys): they
  /// are trained, saved, loaded and digested with the network, which does not run them.
  void Attach(const std::string& name, std::shared_ptr<torch::nn::Module> layers);
  /// Whether a parameter or buffer key ("v2vnet.x.weight") belongs to attached layers.
  bool IsAttached(const std::string& key) const;

 private:
  torch::Tensor Scatter(const torch::Tensor& pillar_features, const PillarTensors& input) const;

  DetectorConfig config_;
  torch::nn::Linear pfn_linear_{nullptr};
  torch::nn::BatchNorm1d pfn_norm_{nullptr};
  std::vector<torch::nn::Sequential> blocks_;
  std::vector<torch::nn::Sequential> upsamples_;
  torch::nn::Conv2d heatmap_head_{nullptr}, box_head_{nullptr}, variance_head_{nullptr};
  std::vector<std::string> attached_;
};
TORCH_MODULE(PointPillarsNet);

/// A batch's HeadTargets as tensors; objects padded to the batch's largest count.
struct TargetTensors {
  torch::Tensor heatmap;  ///< [B, groups, head_ny, head_nx]
  torch::Tensor care;     ///< [B, 1, head_ny, head_nx]
  torch::Tensor index;    ///< [B, K] int64 flat regression cell (0 where padded)
  torch::Tensor code;     ///< [B, K, kBoxCode]
  torch::Tensor valid;    ///< [B, K] float: 1 for a real regression cell, 0 for padding
};

TargetTensors ToTensors(const std::vector<HeadTargets>& targets, const DetectorConfig& config);

/// A training batch as the network takes it: augmented (when asked, drawn from the training
/// seed, `step` and the sample's index) and pillarised, with its head targets.
/// With `senders`, each sample's senders' sweeps (augmented with it) follow the samples in
/// `input`, sample by sample, so that one pass encodes them all.
struct TrainingBatch {
  PillarTensors input;
  TargetTensors targets;
  int objects = 0;  ///< regression targets
  /// [sample][sender]: the sender's row in `input`, or -1 where no point fell in a pillar (and
  /// nothing without `senders`).
  std::vector<std::vector<std::int64_t>> sender_rows;
};
TrainingBatch PrepareBatch(const DetectorConfig& detector, const TrainConfig& config,
                           std::int64_t step, std::vector<DetectorSample>* batch, bool augment,
                           bool senders = false);

struct Losses {
  torch::Tensor total, heatmap, box, uncertainty;
};

/// Heatmap focal loss (normalised by the number of peaks) + L1 on the box code and a KL-style
/// uncertainty term at the regression cells (normalised by their number). `cell`: head cell size
/// (m), turns offsets into metres.
Losses ComputeLosses(const HeadOutput& out, const TargetTensors& targets, const LossConfig& config,
                     double cell);

}  // namespace codiff::pipeline::net

namespace codiff::pipeline::net {

/// Each sample's senders' maps, encoded in the trainer's batch beside the samples' own (training
/// end to end): [sample][sender, in DetectorSample::senders' order] → the sender's maps (every
/// Encode() scale for a method that fuses_scales(), else the neck's map alone), each [C, ny, nx]
/// with gradients; no maps where the sender's sweep put no point in a pillar.
using SenderMaps = std::vector<std::vector<std::vector<torch::Tensor>>>;

/// Fuses a batch's feature maps with what their senders send, for training a feature-fusion
/// method (pipeline/fusion): `features` [B, C, head_ny, head_nx] of the samples (with gradients)
/// to the fused maps of the same shape. A method that fuses every backbone scale (fuses_scales())
/// fuses Encode()'s maps instead, before the neck. `senders` null: the fusion encodes each
/// sender itself, frozen, as at run time.
class BatchFusion {
 public:
  virtual ~BatchFusion() = default;
  virtual bool fuses_scales() const { return false; }
  virtual torch::Tensor Fuse(const torch::Tensor& features,
                             const std::vector<DetectorSample>& batch,
                             const SenderMaps* senders) const = 0;
  /// Encode()'s maps of the batch to the fused ones (only when fuses_scales()).
  virtual std::vector<torch::Tensor> FuseScales(const std::vector<torch::Tensor>& scales,
                                                const std::vector<DetectorSample>& batch,
                                                const SenderMaps* senders) const;
};

/// The network of `detector`, to train it or attach layers to it.
PointPillarsNetImpl& Network(Detector& detector);
/// The network, read only (its parameters, children and mode).
const PointPillarsNetImpl& Network(const Detector& detector);

/// The network's outputs for one sample (batch 1), or nothing if no point fell in a pillar.
/// `max_pillars` > 0 overrides the config's pillar budget. Gradients are recorded unless the
/// caller holds a torch::NoGradGuard. A forward pass leaves the weights and the config as they
/// were, so a const detector runs it (torch's modules only run through non-const handles; the
/// network's mode, train or eval, is the caller's to set on a non-const one).
std::optional<HeadOutput> Forward(const Detector& detector, const DetectorSample& sample,
                                  int max_pillars = 0);
/// Forward in eval mode and without gradients, the network's mode as it was after: a sender's
/// pass while the detector trains (batch norm's running statistics, not the batch's).
std::optional<HeadOutput> ForwardFrozen(const Detector& detector, const DetectorSample& sample);
/// The neck over Encode()'s maps (fused ones, a multi-scale method's), as Forward runs it.
torch::Tensor Neck(const Detector& detector, const std::vector<torch::Tensor>& scales);
/// The heads over a map of the neck's shape [B, head_channels, head_ny, head_nx] (a fused one).
HeadOutput Heads(const Detector& detector, const torch::Tensor& features);

/// Boxes from head outputs of batch 1 (one agent's, or the heads run over a fused map): 3 × 3
/// heatmap peaks above the score threshold, decoded, rotated NMS, variances from the log σ².
std::vector<Detection> DecodeDetections(const DetectorConfig& config, const HeadOutput& out);

/// The architecture tag written into every weights file.
/// v1 was the anchor head (one 3.9 × 1.6 m anchor at 0° and 90°, sine-trick heading and a
/// direction bin); v2 the centre head.
inline constexpr const char* kArchitecture = "codiff-pointpillars-center-v2";

/// Reads the weights or checkpoint file at `path` into `archive`.
/// @throws codiff::Error "PATH: not a readable WHAT (corrupt or truncated)" (`what`: "weights
/// file", "checkpoint") for any file libtorch cannot read, a truncated zip and a damaged
/// TorchScript source alike.
void ReadArchiveFile(const std::string& path, const char* what,
                     torch::serialize::InputArchive* archive);

/// Checks the architecture tag of a loaded weights or checkpoint file and returns the detector
/// config stored with it. @throws codiff::Error naming `path` and `what` ("weights", "checkpoint").
std::string ReadArchiveConfig(torch::serialize::InputArchive& archive, const std::string& path,
                              const char* what);

/// FNV-1a over the config YAML as stored ("codiff_config") and every parameter and buffer of
/// the network, attached layers included (name, type, shape, bytes): written into each weights and
/// checkpoint file
/// ("codiff_digest") and checked after loading, so that a damaged file (libtorch's reader checks
/// no zip CRC) is an error, not a silently worse detector. The stored text, not a re-written
/// one, so that files stay valid when the config gains a field with a default.
std::string StateDigest(const Detector& detector, const std::string& config_yaml);

/// Checks the digest a file stored against the network just loaded from it.
/// @throws codiff::Error naming `path` and `what` on a missing or different digest.
void CheckStateDigest(torch::serialize::InputArchive& archive, const Detector& detector,
                      const std::string& path, const char* what);

/// Reads the network's weights from `archive` into `detector` (its layers attached first).
/// @throws codiff::Error naming `path` and `what` for layers the file holds that nothing attached
/// (a method's weights read as a single-agent detector's) or weights that do not fit.
void LoadNetwork(torch::serialize::InputArchive& archive, Detector* detector,
                 const std::string& path, const char* what);

/// Writes what drew a checkpoint's samples into it ("training_stream"; nothing when empty).
void WriteStreamRecord(const StreamRecord& stream, torch::serialize::OutputArchive* archive);

/// Checks the stream a checkpoint recorded against `stream`, the resumed run's.
/// @throws codiff::Error naming `path` and every setting whose values differ, with both; or, for
/// a non-empty `stream`, that the checkpoint recorded none (written before checkpoints did).
void CheckStreamRecord(torch::serialize::InputArchive& archive, const StreamRecord& stream,
                       const std::string& path);

/// Opens a checkpoint SaveArchive wrote: checks its architecture tag, that its config is
/// `detector`'s and that it recorded `stream` (CheckStreamRecord), loads its network into
/// `detector` and checks the digest; the caller reads its own entries (optimiser, step) from
/// the archive returned. @throws codiff::Error naming `path`, as ReadArchiveFile for a file
/// libtorch cannot read (c10::Error for an unreadable entry).
torch::serialize::InputArchive OpenCheckpoint(Detector* detector, const std::string& path,
                                              const StreamRecord& stream);

/// Writes `net` (and whatever `extra` adds) with the architecture tag, the config and the digest,
/// atomically (temp file + rename). @throws codiff::Error naming `path`.
void SaveArchive(const Detector& detector, const std::string& path,
                 const std::function<void(torch::serialize::OutputArchive*)>& extra = {});

}  // namespace codiff::pipeline::net
