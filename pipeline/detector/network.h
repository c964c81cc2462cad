#pragma once
// The PointPillars network in libtorch (internal to pipeline/detector: only its .cpp files include
// this header, so the rest of the project never parses <torch/torch.h>).
//
//   pillars [M points, 10] --PFN (linear, BN, ReLU, max per pillar)--> [P, C]
//   --scatter--> BEV canvas [B, C, ny, nx]
//   --backbone: blocks of 3x3 convs, each halving the resolution--> strides 2, 4, 8 (in pillars)
//   --upsample every block to stride 2, concatenate--> [B, blocks * U, ny/2, nx/2]
//   --1x1 heads--> class logit, 7 box residuals, 2 direction logits, 3 log variances, per anchor.

#include <torch/torch.h>

#include <functional>
#include <string>

#include "pipeline/detector/anchors.h"
#include "pipeline/detector/detector_config.h"
#include "pipeline/detector/pillars.h"

namespace codiff::pipeline::detail {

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
  torch::Tensor cls;        ///< [B, N] logits
  torch::Tensor box;        ///< [B, N, 7]
  torch::Tensor direction;  ///< [B, N, 2]
  torch::Tensor log_var;    ///< [B, N, 3]: x, y (in anchor-diagonal units²), yaw (rad²)
};

class PointPillarsNetImpl : public torch::nn::Module {
 public:
  explicit PointPillarsNetImpl(const DetectorConfig& config);
  HeadOutput forward(const PillarTensors& input);

 private:
  torch::Tensor Scatter(const torch::Tensor& pillar_features, const PillarTensors& input) const;

  DetectorConfig config_;
  torch::nn::Linear pfn_linear_{nullptr};
  torch::nn::BatchNorm1d pfn_norm_{nullptr};
  std::vector<torch::nn::Sequential> blocks_;
  std::vector<torch::nn::Sequential> upsamples_;
  torch::nn::Conv2d cls_head_{nullptr}, box_head_{nullptr}, direction_head_{nullptr},
      variance_head_{nullptr};
};
TORCH_MODULE(PointPillarsNet);

/// Per-anchor training targets as tensors.
struct TargetTensors {
  torch::Tensor labels;     ///< [B, N] float: 1, 0, -1
  torch::Tensor box;        ///< [B, N, 7]
  torch::Tensor direction;  ///< [B, N] int64
};

struct Losses {
  torch::Tensor total, cls, box, direction, uncertainty;
};

Losses ComputeLosses(const HeadOutput& out, const TargetTensors& targets, const LossConfig& config);

}  // namespace codiff::pipeline::detail

namespace codiff::pipeline::detail {

/// What a Detector holds.
struct DetectorState {
  DetectorConfig config;
  PointPillarsNet net{nullptr};
  Anchors anchors;

  explicit DetectorState(const DetectorConfig& c) : config(c), net(c), anchors(MakeAnchors(c)) {}
};

/// The architecture tag written into every weights file.
inline constexpr const char* kArchitecture = "codiff-pointpillars-uncertainty-v1";

/// Checks the architecture tag of a loaded weights or checkpoint file and returns the detector
/// config stored with it. @throws codiff::Error naming `path` and `what` ("weights", "checkpoint").
std::string ReadArchiveConfig(torch::serialize::InputArchive& archive, const std::string& path,
                              const char* what);

/// FNV-1a over the config YAML and every parameter and buffer of `state.net` (name, type, shape,
/// bytes): written into each weights and checkpoint file ("codiff_digest") and checked after
/// loading, so that a damaged file (libtorch's reader checks no zip CRC) is an error, not a
/// silently worse detector.
std::string StateDigest(const DetectorState& state);

/// Checks the digest a file stored against the network just loaded from it.
/// @throws codiff::Error naming `path` and `what` on a missing or different digest.
void CheckStateDigest(torch::serialize::InputArchive& archive, const DetectorState& state,
                      const std::string& path, const char* what);

/// Writes `net` (and whatever `extra` adds) with the architecture tag, the config and the digest,
/// atomically (temp file + rename). @throws codiff::Error naming `path`.
void SaveArchive(const DetectorState& state, const std::string& path,
                 const std::function<void(torch::serialize::OutputArchive*)>& extra = {});

}  // namespace codiff::pipeline::detail
