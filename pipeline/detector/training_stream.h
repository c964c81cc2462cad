#pragma once
// An endless, shuffled stream of training samples (one per agent per scanned frame) drawn from
// episodes of frame sources: live simulations with fresh seeds (no disk) or dataset folders.
// Consecutive ticks look alike, so samples wait in a pool and leave it in seeded random order.
//
// AheadStream runs a TrainingStream on its own thread, a bounded number of samples ahead of the
// learner, so that simulation (SUMO, Embree) and learning (libtorch) overlap on two cores. It
// yields the same samples in the same order as the stream alone.

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "pipeline/detector/detector.h"
#include "pipeline/frame_source.h"
#include "sim/base/random.h"

namespace codiff::pipeline {

/// The training samples of one frame: by default one per agent (MakeTrainingSample).
using SampleMaker = std::function<std::vector<DetectorSample>(const CooperativeFrame&)>;

class TrainingStream {
 public:
  /// `make_episode(i)` opens the i-th episode's source (i = 0, 1, ...); it is called again
  /// whenever the current one ends. @param pool samples kept for shuffling. @param rare_weight
  /// how much likelier a sample is drawn from the pool when it holds a box (>= loss.min_points
  /// points) of a class outside the first group of the head (trucks, buses, two-wheelers by
  /// default): class-balanced sampling in the spirit of CBGS (Zhu et al.); 1 = uniform.
  /// @param make_samples what a frame yields (empty: one sample per agent).
  TrainingStream(std::function<std::unique_ptr<FrameSource>(std::int64_t)> make_episode,
                 const DetectorConfig& config, int pool, std::uint64_t seed,
                 double rare_weight = 1.0, SampleMaker make_samples = {});

  DetectorSample Next();
  std::int64_t episodes() const { return episode_; }
  std::int64_t frames() const { return frames_; }

 private:
  void Refill();
  double Weight(const DetectorSample& sample) const;

  std::function<std::unique_ptr<FrameSource>(std::int64_t)> make_episode_;
  SampleMaker make_samples_;
  DetectorConfig config_;
  std::size_t pool_size_;
  double rare_weight_;
  Rng rng_;
  std::unique_ptr<FrameSource> source_;
  std::vector<DetectorSample> pool_;
  std::vector<double> weights_;  ///< same order as pool_
  std::int64_t episode_ = 0;
  std::int64_t frames_ = 0;
};

class AheadStream {
 public:
  /// Starts drawing from `stream` (which must outlive this) on a thread, at most `capacity`
  /// samples ahead.
  AheadStream(TrainingStream* stream, int capacity);
  /// Stops the thread (after the sample it is making).
  ~AheadStream();
  AheadStream(const AheadStream&) = delete;
  AheadStream& operator=(const AheadStream&) = delete;
  AheadStream(AheadStream&&) = delete;
  AheadStream& operator=(AheadStream&&) = delete;

  /// The next sample; rethrows what the stream threw on the thread.
  DetectorSample Next();

 private:
  void Run();

  TrainingStream* stream_;
  std::size_t capacity_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<DetectorSample> queue_;
  std::exception_ptr error_;
  bool stop_ = false;
  std::thread thread_;  ///< last: starts once everything above exists
};

}  // namespace codiff::pipeline
