#pragma once
// The training cache's latent level: what the TCM's denoiser trains on, computed once by the
// frozen encoder, base fusion and codec from a level-1 frame cache (pipeline/cache/frame_cache.h)
// and stored in fp16, so that a denoiser step costs the denoiser alone. One record per ego-frame:
//
//   z_base     E(base): the latent of the base fusion of the messages as received   [c, H, W]
//   z_truth    E(truth): the latent of the base fusion of every sender's sweep of tick t placed
//              with its true pose (the testbed's privileged target)                   [c, H, W]
//   condition  the agents' latents, masks and meta planes, the ego first (ConditionSlots,
//              AgentMeta: message age, pose confirmed, observed cells)        [S, c | 1 | 3, H, W]
//
// A record is a pure function of the record's index, the level's seed and its sampling (the
// sample of ego-frame i: the i-th clip of ShuffledClips, one of its agents as the ego, the noise
// and delays of CooperativeTrainingSample), so a level grows and resumes shard by shard.
//
//   DIR/latents.json         the key in clear (the frame caches' digests, the digest of the
//                            weights' encoder, base fusion and codec, τ, slots, sampling, seed)
//                            and every shard with its record count, bytes and FNV-1a digest
//   DIR/shard-NNNNN.pt       records as one tensor each [channels, H, W] fp16 (RecordChannels)
//
// A level is read only by a run of the same key (RequireSameKey of the frame cache: the one
// refusal path, naming the fields that differ); a shard whose bytes do not match its digest is an
// error naming its path (`codiff cache latents` builds it again), never read as zeros.
//
//   LatentSpec spec{{"C/train"}, sampling, 7, 3000};
//   BuildLatents(&detector, spec, "C/train-latents");
//   const auto level = LatentLevel::Open("C/train-latents", LatentKey(detector, spec));
//
// Torch-free: the records themselves are read through latent_records.h.

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/cache/frame_cache.h"
#include "pipeline/cooperative/fusion.h"
#include "pipeline/detector/detector.h"

namespace codiff::pipeline::tcm {

/// Bump when a record's layout or its computation changes.
inline constexpr const char* kLatentLevelFormat = "codiff-latent-level-1";

/// What a latent level is made of.
struct LatentSpec {
  std::vector<std::string> caches;  ///< level-1 frame cache folders
  CooperativeSampling sampling;     ///< truth is set by the builder
  std::uint64_t seed = 7;
  std::int64_t records = 0;
  int records_per_shard = 64;
};

/// The key of a level of `spec` over `detector` (its record count aside: growing is not a new
/// level). @throws codiff::Error for weights without a TCM, or as FrameCache::Open.
CacheKey LatentKey(const Detector& detector, const LatentSpec& spec);

/// FNV-1a over every parameter and buffer of the network but the denoiser's: what a record
/// depends on (encoder, neck, heads, base fusion, codec).
std::string FrozenPartsDigest(const Detector& detector);

struct LatentBuildReport {
  std::int64_t built = 0, kept = 0, bytes = 0;
  double seconds = 0.0;  ///< of the records built now
};

/// Builds records 0..spec.records-1 into `dir` with `detector` (put in eval mode), keeping the
/// shards already there (a level of another key is refused). Each shard is written whole, then
/// listed, so an interrupt loses only the shard in progress. `stop_after_s` > 0 stops at the
/// first shard boundary after it; `progress` gets the records done.
LatentBuildReport BuildLatents(Detector* detector, const LatentSpec& spec, const std::string& dir,
                               double stop_after_s = 0.0,
                               const std::function<void(std::int64_t)>& progress = {});

/// A latent level read into memory: every shard checked against its digest.
class LatentLevel {
 public:
  /// @throws codiff::Error naming the folder or shard: no manifest, another format, a key other
  /// than `wanted` (the differing fields; an empty `wanted` takes any), a shard missing or
  /// damaged.
  static std::shared_ptr<const LatentLevel> Open(const std::string& dir, const CacheKey& wanted);
  /// Open for training `weights`' denoiser: the stored key with the fields the weights determine
  /// (the frozen parts' digest, τ, slots, base fusion) wanted as theirs.
  static std::shared_ptr<const LatentLevel> Open(const std::string& dir, const Detector& weights);

  const std::string& dir() const { return dir_; }
  const CacheKey& key() const { return key_; }
  const std::string& digest() const { return digest_; }
  std::int64_t size() const;
  int latent() const { return latent_; }
  int slots() const { return slots_; }
  std::int64_t bytes() const;
  /// "latents DIR (<digest>, N records of [C, H, W] fp16, M MB)".
  std::string Describe() const;

  struct Records;  ///< the stored tensors (latent_records.h)
  const Records& records() const { return *records_; }

 private:
  std::string dir_;
  CacheKey key_;
  std::string digest_;
  int latent_ = 0, slots_ = 0;
  std::shared_ptr<Records> records_;
};

}  // namespace codiff::pipeline::tcm
