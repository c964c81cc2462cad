#pragma once
// What an ego receives at one tick: each other agent's message through the channel
// (sim/channel.h) — the sender's data from tick t - delay, its true and its noisy pose — taken
// from a history of frames. Ground truth stays at t.

#include <cstdint>
#include <deque>
#include <functional>
#include <vector>

#include "pipeline/frames.h"
#include "sim/channel.h"

namespace codiff::pipeline {

/// The last `capacity` frames, by tick.
class FrameHistory {
 public:
  explicit FrameHistory(std::size_t capacity) : capacity_(capacity) {}
  void Push(CooperativeFrame frame);
  /// The frame of `tick`, or nullptr if it is not (or no longer) kept.
  const CooperativeFrame* At(std::int64_t tick) const;
  const CooperativeFrame& Latest() const { return frames_.back(); }
  bool empty() const { return frames_.empty(); }

 private:
  std::size_t capacity_;
  std::deque<CooperativeFrame> frames_;
};

struct Message {
  int sender = 0;
  sim::Transmission transmission;    ///< delivered?, delay, true and noisy pose
  const AgentFrame* data = nullptr;  ///< the sender's data of tick t - delay (when delivered)
};

/// What a sender's messages weigh on the channel's link model, by sender id.
using MessageSizes = std::function<sim::MessageSize(int sender)>;

/// Messages to the ego (agent id `ego_id`) at the latest tick of `history`, one per other agent
/// of that tick, and the ego's own (possibly noisy, per_frame mode) pose as messages[0]. With a
/// link model on the channel, `sizes` says what each sender's messages weigh (null: nothing).
std::vector<Message> Receive(const FrameHistory& history, int ego_id, const sim::Channel& channel,
                             const MessageSizes& sizes = nullptr);

/// @throws codiff::Error if the channel's longest delay does not fit in a recording of `frames`.
void CheckDelayFits(const sim::Channel& channel, std::int64_t frames, const std::string& source);

}  // namespace codiff::pipeline
