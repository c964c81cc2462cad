#pragma once
// An endless, shuffled stream of training samples (one per agent per scanned frame) drawn from
// episodes of frame sources: live simulations with fresh seeds (no disk) or dataset folders.
// Consecutive ticks look alike, so samples wait in a pool and leave it in seeded random order.

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "pipeline/detector/detector.h"
#include "pipeline/frame_source.h"
#include "sim/random.h"

namespace codiff::pipeline {

class TrainingStream {
 public:
  /// `make_episode(i)` opens the i-th episode's source (i = 0, 1, ...); it is called again
  /// whenever the current one ends. @param pool samples kept for shuffling.
  TrainingStream(std::function<std::unique_ptr<FrameSource>(std::int64_t)> make_episode,
                 const DetectorConfig& config, int pool, std::uint64_t seed);

  DetectorSample Next();
  std::int64_t episodes() const { return episode_; }
  std::int64_t frames() const { return frames_; }

 private:
  void Refill();

  std::function<std::unique_ptr<FrameSource>(std::int64_t)> make_episode_;
  DetectorConfig config_;
  std::size_t pool_size_;
  sim::Rng rng_;
  std::unique_ptr<FrameSource> source_;
  std::vector<DetectorSample> pool_;
  std::int64_t episode_ = 0;
  std::int64_t frames_ = 0;
};

}  // namespace codiff::pipeline
