#include "pipeline/detector/training_stream.h"

#include <algorithm>

#include "sim/error.h"

namespace codiff::pipeline {

TrainingStream::TrainingStream(
    std::function<std::unique_ptr<FrameSource>(std::int64_t)> make_episode,
    const DetectorConfig& config, int pool, std::uint64_t seed)
    : make_episode_(std::move(make_episode)),
      config_(config),
      pool_size_(static_cast<std::size_t>(std::max(1, pool))),
      rng_(seed) {}

void TrainingStream::Refill() {
  int empty_episodes = 0;
  while (pool_.size() < pool_size_) {
    if (!source_) source_ = make_episode_(episode_++);
    std::optional<CooperativeFrame> frame = source_->Next();
    if (!frame) {
      source_.reset();
      if (++empty_episodes > 3) throw MakeError("training data: sources yield no frames");
      continue;
    }
    empty_episodes = 0;
    ++frames_;
    for (std::size_t a = 0; a < frame->agents.size(); ++a) {
      pool_.push_back(MakeTrainingSample(*frame, a, config_));
    }
  }
}

DetectorSample TrainingStream::Next() {
  Refill();
  const std::size_t pick = rng_.Below(pool_.size());
  std::swap(pool_[pick], pool_.back());
  DetectorSample sample = std::move(pool_.back());
  pool_.pop_back();
  return sample;
}

}  // namespace codiff::pipeline
