#include "pipeline/detector/training_stream.h"

#include <algorithm>
#include <numeric>

#include "sim/base/error.h"

namespace codiff::pipeline {

TrainingStream::TrainingStream(
    std::function<std::unique_ptr<FrameSource>(std::int64_t)> make_episode,
    const DetectorConfig& config, int pool, std::uint64_t seed, double rare_weight,
    SampleMaker make_samples)
    : make_episode_(std::move(make_episode)),
      make_samples_(std::move(make_samples)),
      config_(config),
      pool_size_(static_cast<std::size_t>(std::max(1, pool))),
      rare_weight_(rare_weight),
      rng_(seed) {
  if (!(rare_weight >= 1.0)) throw MakeError("training stream: rare_weight must be >= 1");
  if (!make_samples_) {
    make_samples_ = [config](const CooperativeFrame& frame) {
      std::vector<DetectorSample> samples;
      for (std::size_t a = 0; a < frame.agents.size(); ++a) {
        samples.push_back(MakeTrainingSample(frame, a, config));
      }
      return samples;
    };
  }
}

double TrainingStream::Weight(const DetectorSample& sample) const {
  for (const TrainingBox& b : sample.boxes) {
    if (b.points >= config_.loss.min_points && config_.head.GroupOf(b.cls) > 0) return rare_weight_;
  }
  return 1.0;
}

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
    for (DetectorSample& sample : make_samples_(*frame)) {
      weights_.push_back(Weight(sample));
      pool_.push_back(std::move(sample));
    }
  }
}

DetectorSample TrainingStream::Next() {
  Refill();
  // A weighted draw: the first sample whose cumulative weight passes u * total.
  const double total = std::accumulate(weights_.begin(), weights_.end(), 0.0);
  double u = rng_.Uniform() * total;
  std::size_t pick = 0;
  while (pick + 1 < pool_.size() && u >= weights_[pick]) u -= weights_[pick++];
  std::swap(pool_[pick], pool_.back());
  std::swap(weights_[pick], weights_.back());
  DetectorSample sample = std::move(pool_.back());
  pool_.pop_back();
  weights_.pop_back();
  return sample;
}

AheadStream::AheadStream(TrainingStream* stream, int capacity)
    : stream_(stream),
      capacity_(static_cast<std::size_t>(std::max(1, capacity))),
      thread_([this] { Run(); }) {}

AheadStream::~AheadStream() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  thread_.join();
}

void AheadStream::Run() {
  try {
    while (true) {
      {
        std::unique_lock<std::mutex> lock(mutex_);
        changed_.wait(lock, [this] { return stop_ || queue_.size() < capacity_; });
        if (stop_) return;
      }
      DetectorSample sample = stream_->Next();
      {
        const std::lock_guard<std::mutex> lock(mutex_);
        queue_.push_back(std::move(sample));
      }
      changed_.notify_all();
    }
  } catch (...) {
    const std::lock_guard<std::mutex> lock(mutex_);
    error_ = std::current_exception();
    changed_.notify_all();
  }
}

DetectorSample AheadStream::Next() {
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait(lock, [this] { return !queue_.empty() || error_; });
  if (queue_.empty()) std::rethrow_exception(error_);
  DetectorSample sample = std::move(queue_.front());
  queue_.pop_front();
  lock.unlock();
  changed_.notify_all();
  return sample;
}

}  // namespace codiff::pipeline
