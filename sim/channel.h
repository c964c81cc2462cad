#pragma once
// The communication channel between agents: pose noise, delay, loss and range, following the
// field's protocols (CoAlign, HEAL, OpenCOOD / V2X-ViT, CoBEVFlow) so that numbers stay comparable:
//
//   pose noise  Gaussian or Laplace; x and y with sigma_t (m), yaw with sigma_r (degrees);
//     per_frame   a fresh draw per agent per frame, the ego included (CoAlign, HEAL);
//     fixed_bias  one draw per non-ego agent for the whole run, on x, y, z and yaw (OpenCOOD,
//                 V2X-ViT, whose re-seeded RNG makes the "noise" a constant bias);
//   delay       none | fixed ms | uniform U(0, ms) | binomial B(n, p) frames (CoBEVFlow); in frames
//               of 100 ms (ms // 100, as OpenCOOD): the delayed agent sends its points and pose of
//               frame t - k, while ground truth stays at t;
//   loss        each message lost with a probability;
//   range       messages from farther than the range never arrive;
//   link        optional, link_mbps per sender -> receiver link: a message of B bits is on the
//               air for B / link_mbps µs after the delay, so its age at the receiver is the delay
//               plus that, in whole frames (rounded down, as the delay). The sender sends one
//               message at a time: the newest data whenever the link is free, which for
//               messages of up to B_max bits is every P = ceil(B_max / link_mbps / frame)
//               frames (at a phase drawn once per run and link). The ego gets the newest message
//               that has arrived: messages of boxes barely notice a 10 Mbit/s link, 88 Mbit
//               feature maps are seconds old on it;
//   attackers   faulty or adversarial senders (sim/attacker.h): the channel applies pose offsets,
//               non-finite poses and replays here and marks the message with the attack, whose
//               content part (ghost boxes and points, non-finite boxes and points) the receiving
//               pipeline applies (pipeline/cooperative/attacks.h). The ego never attacks itself.
//
// Every draw comes from its own stream seeded by (seed, purpose, tick, sender, receiver), so the
// result does not depend on the order in which messages are asked for.

#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "sim/base/random.h"
#include "sim/scenario.h"
#include "sim/world_state.h"

namespace codiff::sim {

/// What a sender's messages weigh on the link (ChannelConfig::link_mbps); ignored without one.
struct MessageSize {
  double max_bits = 0;  ///< the largest message the sender can make: sets its send period
  /// The size of the message it makes of its data of a tick (null: every one max_bits).
  std::function<double(std::int64_t tick)> bits_at;
  double BitsAt(std::int64_t tick) const { return bits_at ? bits_at(tick) : max_bits; }
};

/// What the ego receives from one agent at one tick.
struct Transmission {
  bool delivered = false;
  std::string reason;      ///< why not: "lost", "out of range", "no data that old yet"
  int delay_frames = 0;    ///< the message carries the sender's data of tick t - delay_frames
  PlanarPose true_pose;    ///< the sender's true LiDAR pose at the time it measured
  PlanarPose noisy_pose;   ///< the pose it reports (with the channel's noise and any attack)
  std::int64_t stamp = 0;  ///< the tick the message says its data is from
  int attacker = -1;       ///< index into ChannelConfig::attackers of the sender, or -1
  std::optional<AttackKind> attack;  ///< the attack applied to this message (none: honest)
  double transmit_ms = 0;            ///< time on the link (0 without a link model)
  /// With a link model: the message arrived at an earlier tick and is still the newest the
  /// receiver has (it holds it until the next one comes), not a new arrival.
  bool held = false;
};

class Channel {
 public:
  explicit Channel(const ChannelConfig& config, double frame_seconds = 0.1);

  /// The pose noise agent `agent` reports at tick `tick`: a pose offset applied to its true pose
  /// (also for the ego in per_frame mode). Zero for the ego in fixed_bias mode.
  PlanarPose Noisy(const PlanarPose& true_pose, int agent, std::int64_t tick, bool is_ego) const;

  /// The standard deviation of each pose's x and y (m) and yaw (rad) under this noise: sigma_t
  /// and sigma_r for Gaussian noise, √2 times them for Laplace's scale. What a receiver may
  /// assume of every received pose (the stated noise, as the delay bound is stated).
  std::pair<double, double> PoseStdDev() const;

  /// The delay, in frames, of agent `sender`'s message to `receiver` at tick `tick`.
  int DelayFrames(int sender, int receiver, std::int64_t tick) const;

  /// Whether a message is lost (range aside).
  bool Lost(int sender, int receiver, std::int64_t tick) const;

  /// The delay of a message of `sender` to `receiver` the link model adds its time on the air
  /// to, in ms: drawn per message (the tick its data is from).
  double DelayMs(int sender, int receiver, std::int64_t tick) const;

  /// Whether the channel has a link model (ChannelConfig::link_mbps > 0).
  bool HasLink() const { return config_.link_mbps > 0; }
  /// Time on the link of a message of `bits` (0 without a link model).
  double TransmitMs(double bits) const;
  /// Frames between the messages a sender sends when its largest is `max_bits`: 1 without a
  /// link model or when a message takes at most a frame.
  int LinkPeriodFrames(double max_bits) const;

  /// The largest age a message can have on arrival, in frames: the delay, and with a link model
  /// the time on the air of a message of `max_bits` and the wait for the sender's next send.
  int MaxDelayFrames(double max_bits = 0) const;

  /// Frames of history a receiver must keep: the largest delay or replay age.
  int MaxAgeFrames(double max_bits = 0) const;

  /// The attacker entry (index into config().attackers) agent `agent` follows, or -1 when it is
  /// honest: the first entry that lists it or, for a `fraction` entry, whose draw (once per run
  /// and agent) picked it.
  int AttackerOf(int agent) const;

  /// The pose a pose_offset attacker reports instead of `pose`: moved by offset_m in a direction
  /// drawn once per run and agent, and turned by +offset_deg.
  PlanarPose OffsetPose(const PlanarPose& pose, int agent, const AttackerConfig& attacker) const;

  /// A stream for one purpose and (tick, a, b), independent of the order of calls (for the
  /// content attacks the pipeline applies).
  Rng Stream(const std::string& purpose, std::int64_t tick, int a, int b) const;

  /// Everything at once for sender -> receiver at tick `tick`: `pose_at` gives the sender's true
  /// pose at an earlier tick (or nullptr when there is no data that old); `distance` is the true
  /// distance between the two now; `size`, what its messages weigh on the link model.
  template <typename PoseAt>
  Transmission Send(int sender, int receiver, std::int64_t tick, double distance, PoseAt&& pose_at,
                    const MessageSize& size = {}) const {
    Transmission t;
    if (config_.range > 0 && distance > config_.range) {
      t.reason = "out of range";
      return t;
    }
    if (sender != receiver && !HasLink() && Lost(sender, receiver, tick)) {
      t.reason = "lost";
      return t;
    }
    t.attacker = sender == receiver ? -1 : AttackerOf(sender);
    if (t.attacker >= 0 && config_.attackers[t.attacker].kind == AttackKind::kReplay) {
      // The message of `age` frames ago, as it was sent then (no delay of its own).
      const int age = ReplayFrames(config_.attackers[t.attacker]);
      if (const PlanarPose* old = pose_at(tick - age)) {
        Deliver(*old, sender, tick - age, false, &t);
        t.delay_frames = age;
        t.stamp = config_.attackers[t.attacker].stamp == "old" ? tick - age : tick;
        t.attack = AttackKind::kReplay;
        return t;
      }
    }
    if (sender != receiver && HasLink()) {
      if (!NewestArrived(sender, receiver, tick, size, pose_at, &t)) return t;
      if (t.attacker >= 0) Corrupt(sender, &t);
      return t;
    }
    t.delay_frames = sender == receiver ? 0 : DelayFrames(sender, receiver, tick);
    const PlanarPose* pose = pose_at(tick - t.delay_frames);
    if (pose == nullptr) {
      t.reason = "no data that old yet";
      return t;
    }
    Deliver(*pose, sender, tick - t.delay_frames, sender == receiver, &t);
    if (t.attacker >= 0) Corrupt(sender, &t);
    return t;
  }

  const ChannelConfig& config() const { return config_; }

 private:
  // Marks `t` delivered with the sender's data of tick `data_tick` (pose, noise, stamp).
  void Deliver(const PlanarPose& pose, int sender, std::int64_t data_tick, bool is_ego,
               Transmission* t) const;
  // Applies the pose part of a non-replay attack and names the attack on the message.
  void Corrupt(int sender, Transmission* t) const;
  int ReplayFrames(const AttackerConfig& attacker) const;
  // The link model's send schedule: every period-th tick from the link's phase.
  bool SendsAt(int sender, int receiver, std::int64_t tick, int period) const;
  // Whole frames a message of `bits` with the delay `delay_ms` is old when it arrives.
  int ArrivalAgeFrames(double delay_ms, double bits) const;

  // With a link model: the newest message that has arrived by `tick`, the newest data first,
  // delivered into `t`; false (with the reason) when none has.
  template <typename PoseAt>
  bool NewestArrived(int sender, int receiver, std::int64_t tick, const MessageSize& size,
                     PoseAt&& pose_at, Transmission* t) const {
    const int period = LinkPeriodFrames(size.max_bits);
    const int oldest = MaxDelayFrames(size.max_bits);
    bool lost = false;
    for (int k = 0; k <= oldest; ++k) {
      const std::int64_t data_tick = tick - k;
      if (!SendsAt(sender, receiver, data_tick, period)) continue;
      // Each message is lost or not once (keyed by its data's tick): the ego then has an older.
      if (Lost(sender, receiver, data_tick)) {
        lost = true;
        continue;
      }
      const PlanarPose* pose = pose_at(data_tick);
      if (pose == nullptr) break;  // older data is not there either
      const double bits = size.BitsAt(data_tick);
      const int arrival_age = ArrivalAgeFrames(DelayMs(sender, receiver, data_tick), bits);
      if (arrival_age > k) continue;
      Deliver(*pose, sender, data_tick, false, t);
      t->delay_frames = k;
      t->transmit_ms = TransmitMs(bits);
      t->held = arrival_age < k;
      return true;
    }
    t->reason = lost ? "lost" : "no message arrived yet";
    return false;
  }

  ChannelConfig config_;
  double frame_seconds_;
};

}  // namespace codiff::sim
