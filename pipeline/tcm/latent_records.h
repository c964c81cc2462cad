#pragma once
// The records of a latent level (latent_level.h) as tensors: how one is computed, stored and
// read back. Internal to the TCM's training and its tests: it speaks torch.

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "pipeline/detector/detector.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/tcm/latent_level.h"
#include "pipeline/tcm/tcm_layers.h"

namespace codiff::pipeline::tcm {

/// A cooperative sample's agents placed in the ego's frame at the neck's level (fusion::
/// SampleAgents: the ego's map `own`, each sender encoded frozen and warped with its believed
/// pose, or with `truth` its sweep of tick t with its true pose) and their base fusion (TcmBase).
struct PlacedAgents {
  std::vector<fusion::AgentMap> agents;
  torch::Tensor base;
};
PlacedAgents PlaceForTcm(const Detector& detector, const torch::Tensor& own,
                         const DetectorSample& sample, bool truth);

/// One ego-frame (fp32 when computed or read).
struct LatentRecord {
  torch::Tensor z_base, z_truth;  ///< [c, H, W]
  ConditionSlots condition;       ///< batch dimension 1; extras always filled
};

/// The record of one cooperative sample with truth sweeps (CooperativeSampling::truth), as the
/// diffusion stage computes it live: the frozen encoder and neck over the ego's sweep, the
/// senders placed by SampleAgents, their base fusion (TcmBase) and the truth's, all encoded.
/// The network is put in eval mode. @throws codiff::Error for weights without a TCM or a sample
/// without truth sweeps.
LatentRecord LatentRecordOf(Detector* detector, const DetectorSample& sample);

/// The cooperative sample of record i of a level of `spec`: clip i of the caches' shuffled
/// frames, one of its agents as the ego, noise and delays from the level's seed and i, with
/// truth sweeps. @throws codiff::Error as FrameCache::Open.
DetectorSample RecordSampleOf(const Detector& detector, const LatentSpec& spec, std::int64_t i);

/// The channels of a record's stored tensor, in order: z_base, z_truth, S slot latents, S masks,
/// S × kMetaPlanes meta planes.
int RecordChannels(int latent, int slots);

/// A record split from its stored tensor [RecordChannels, h, w] (any dtype; returned in fp32).
/// @throws codiff::Error for another channel count.
LatentRecord SplitRecord(const torch::Tensor& stored, int latent, int slots);
/// A record joined into one tensor (fp16).
torch::Tensor JoinRecord(const LatentRecord& record);

struct LatentLevel::Records {
  std::vector<torch::Tensor> stored;  ///< [RecordChannels, H, W] fp16 each
};

/// Record r of `level` (or its crop [y, y + h) × [x, x + w)), in fp32. @throws codiff::Error
/// naming the level for a crop outside the record.
LatentRecord RecordOf(const LatentLevel& level, std::int64_t r);
LatentRecord CropOf(const LatentLevel& level, std::int64_t r, std::int64_t y, std::int64_t x,
                    std::int64_t h, std::int64_t w);

}  // namespace codiff::pipeline::tcm
