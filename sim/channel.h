#pragma once
// The communication channel between agents: pose noise, delay, loss and range, following the
// field's protocols (shared/REFERENCE.md §3) so that numbers stay comparable:
//
//   pose noise  Gaussian or Laplace; x and y with sigma_t (m), yaw with sigma_r (degrees);
//     per_frame   a fresh draw per agent per frame, the ego included (CoAlign, HEAL);
//     fixed_bias  one draw per non-ego agent for the whole run, on x, y, z and yaw (OpenCOOD,
//                 V2X-ViT, whose re-seeded RNG makes the "noise" a constant bias);
//   delay       none | fixed ms | uniform U(0, ms) | binomial B(n, p) frames (CoBEVFlow); in frames
//               of 100 ms (ms // 100, as OpenCOOD): the delayed agent sends its points and pose of
//               frame t - k, while ground truth stays at t;
//   loss        each message lost with a probability;
//   range       messages from farther than the range never arrive.
//
// Every draw comes from its own stream seeded by (seed, purpose, tick, sender, receiver), so the
// result does not depend on the order in which messages are asked for.

#include <cstdint>
#include <string>

#include "sim/scenario.h"
#include "sim/world_state.h"

namespace codiff::sim {

/// What the ego receives from one agent at one tick.
struct Transmission {
  bool delivered = false;
  std::string reason;       ///< why not: "lost", "out of range", "no data that old yet"
  int delay_frames = 0;     ///< the message carries the sender's data of tick t - delay_frames
  PlanarPose true_pose;     ///< the sender's true LiDAR pose at the time it measured
  PlanarPose noisy_pose;    ///< the pose it reports (with the channel's noise)
};

class Channel {
 public:
  explicit Channel(const ChannelConfig& config, double frame_seconds = 0.1);

  /// The pose noise agent `agent` reports at tick `tick`: a pose offset applied to its true pose
  /// (also for the ego in per_frame mode). Zero for the ego in fixed_bias mode.
  PlanarPose Noisy(const PlanarPose& true_pose, int agent, std::int64_t tick, bool is_ego) const;

  /// The delay, in frames, of agent `sender`'s message to `receiver` at tick `tick`.
  int DelayFrames(int sender, int receiver, std::int64_t tick) const;

  /// Whether a message is lost (range aside).
  bool Lost(int sender, int receiver, std::int64_t tick) const;

  /// The largest delay this channel can produce, in frames.
  int MaxDelayFrames() const;

  /// Everything at once for sender -> receiver at tick `tick`: `pose_at` gives the sender's true
  /// pose at an earlier tick (or nullptr when there is no data that old); `distance` is the true
  /// distance between the two now.
  template <typename PoseAt>
  Transmission Send(int sender, int receiver, std::int64_t tick, double distance,
                    PoseAt&& pose_at) const {
    Transmission t;
    if (config_.range > 0 && distance > config_.range) {
      t.reason = "out of range";
      return t;
    }
    if (sender != receiver && Lost(sender, receiver, tick)) {
      t.reason = "lost";
      return t;
    }
    t.delay_frames = sender == receiver ? 0 : DelayFrames(sender, receiver, tick);
    const PlanarPose* pose = pose_at(tick - t.delay_frames);
    if (pose == nullptr) {
      t.reason = "no data that old yet";
      return t;
    }
    t.delivered = true;
    t.true_pose = *pose;
    t.noisy_pose = Noisy(*pose, sender, tick - t.delay_frames, sender == receiver);
    return t;
  }

  const ChannelConfig& config() const { return config_; }

 private:
  ChannelConfig config_;
  double frame_seconds_;
};

}  // namespace codiff::sim
