#include "sim/channel.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "sim/base/files.h"
#include "sim/base/random.h"
#include "sim/sumo_convert.h"

namespace codiff::sim {

Channel::Channel(const ChannelConfig& config, double frame_seconds)
    : config_(config), frame_seconds_(frame_seconds) {
  ValidateChannel(config_, "<channel>");
}

namespace {
// An RNG for one purpose and one (tick, a, b): independent of the order of calls.
Rng StreamFor(std::int64_t seed, const std::string& purpose, std::int64_t tick, int a, int b) {
  const std::string key =
      purpose + "/" + std::to_string(tick) + "/" + std::to_string(a) + "/" + std::to_string(b);
  return Rng(Fnv1a(key, static_cast<std::uint64_t>(seed) ^ 0x5bd1e9955bd1e995ULL));
}
}  // namespace

Rng Channel::Stream(const std::string& purpose, std::int64_t tick, int a, int b) const {
  return StreamFor(config_.seed, purpose, tick, a, b);
}

PlanarPose Channel::Noisy(const PlanarPose& true_pose, int agent, std::int64_t tick,
                          bool is_ego) const {
  PlanarPose noisy = true_pose;
  if (config_.sigma_t == 0 && config_.sigma_r == 0) return noisy;
  const bool fixed = config_.mode == "fixed_bias";
  if (fixed && is_ego) return noisy;
  // fixed_bias: one draw per agent for the run (tick 0); per_frame: one per agent and tick.
  const std::int64_t key_tick = fixed ? 0 : tick;
  Rng rng = StreamFor(config_.seed, "pose", key_tick, agent, 0);
  auto draw = [&] { return config_.noise == "laplace" ? rng.Laplace() : rng.Gaussian(); };
  noisy.position.x() += config_.sigma_t * draw();
  noisy.position.y() += config_.sigma_t * draw();
  if (fixed) noisy.position.z() += config_.sigma_t * draw();
  noisy.yaw = WrapAngle(noisy.yaw + config_.sigma_r * M_PI / 180.0 * draw());
  return noisy;
}

std::pair<double, double> Channel::PoseStdDev() const {
  const double spread = config_.noise == "laplace" ? std::sqrt(2.0) : 1.0;
  return {spread * config_.sigma_t, spread * config_.sigma_r * M_PI / 180.0};
}

int Channel::DelayFrames(int sender, int receiver, std::int64_t tick) const {
  const double frame_ms = frame_seconds_ * 1000.0;
  if (config_.delay == "fixed")
    return static_cast<int>(std::floor(config_.delay_ms / frame_ms + 1e-9));
  if (config_.delay == "uniform") {
    Rng rng = StreamFor(config_.seed, "delay", tick, sender, receiver);
    return static_cast<int>(std::floor(rng.Uniform() * config_.delay_ms / frame_ms));
  }
  if (config_.delay == "binomial") {
    Rng rng = StreamFor(config_.seed, "delay", tick, sender, receiver);
    int frames = 0;
    for (int i = 0; i < config_.binomial_n; ++i)
      frames += rng.Uniform() < config_.binomial_p ? 1 : 0;
    return frames;
  }
  return 0;
}

bool Channel::Lost(int sender, int receiver, std::int64_t tick) const {
  if (config_.loss <= 0) return false;
  Rng rng = StreamFor(config_.seed, "loss", tick, sender, receiver);
  return rng.Uniform() < config_.loss;
}

double Channel::DelayMs(int sender, int receiver, std::int64_t tick) const {
  if (config_.delay == "fixed") return config_.delay_ms;
  if (config_.delay == "uniform") {
    return StreamFor(config_.seed, "delay", tick, sender, receiver).Uniform() * config_.delay_ms;
  }
  if (config_.delay == "binomial") {
    return DelayFrames(sender, receiver, tick) * frame_seconds_ * 1000.0;
  }
  return 0.0;
}

double Channel::TransmitMs(double bits) const {
  return HasLink() ? bits / (config_.link_mbps * 1e3) : 0.0;  // Mbit/s = 1e3 bits per ms
}

int Channel::LinkPeriodFrames(double max_bits) const {
  const double frames = TransmitMs(max_bits) / (frame_seconds_ * 1000.0);
  return std::max(1, static_cast<int>(std::ceil(frames - 1e-9)));
}

int Channel::ArrivalAgeFrames(double delay_ms, double bits) const {
  return static_cast<int>(
      std::floor((delay_ms + TransmitMs(bits)) / (frame_seconds_ * 1000.0) + 1e-9));
}

bool Channel::SendsAt(int sender, int receiver, std::int64_t tick, int period) const {
  if (period <= 1) return true;
  const auto phase =
      static_cast<std::int64_t>(Stream("link_phase", 0, sender, receiver).Uniform() * period);
  return ((tick - phase) % period + period) % period == 0;
}

int Channel::MaxDelayFrames(double max_bits) const {
  // The slowest message: the longest delay and, with a link model, the largest message, which
  // then waits up to a period for the sender's next send (without one: no time on the air, a
  // period of 1).
  const double longest_ms = config_.delay == "binomial" ? config_.binomial_n * frame_seconds_ * 1e3
                            : config_.delay == "none"   ? 0.0
                                                        : config_.delay_ms;
  return ArrivalAgeFrames(longest_ms, max_bits) + LinkPeriodFrames(max_bits) - 1;
}

}  // namespace codiff::sim

namespace codiff::sim {

int Channel::ReplayFrames(const AttackerConfig& attacker) const {
  return static_cast<int>(std::floor(attacker.age_ms / (frame_seconds_ * 1000.0) + 1e-9));
}

int Channel::MaxAgeFrames(double max_bits) const {
  int frames = MaxDelayFrames(max_bits);
  for (const AttackerConfig& a : config_.attackers) {
    if (a.kind == AttackKind::kReplay) frames = std::max(frames, ReplayFrames(a));
  }
  return frames;
}

int Channel::AttackerOf(int agent) const {
  for (std::size_t i = 0; i < config_.attackers.size(); ++i) {
    const AttackerConfig& a = config_.attackers[i];
    if (std::find(a.agents.begin(), a.agents.end(), agent) != a.agents.end()) {
      return static_cast<int>(i);
    }
    if (a.agents.empty() && a.fraction > 0 &&
        Stream("attacker", 0, agent, static_cast<int>(i)).Uniform() < a.fraction) {
      return static_cast<int>(i);
    }
  }
  return -1;
}

PlanarPose Channel::OffsetPose(const PlanarPose& pose, int agent,
                               const AttackerConfig& attacker) const {
  const double direction = 2.0 * M_PI * Stream("attack_direction", 0, agent, 0).Uniform();
  PlanarPose out = pose;
  out.position.x() += attacker.offset_m * std::cos(direction);
  out.position.y() += attacker.offset_m * std::sin(direction);
  out.yaw = WrapAngle(pose.yaw + attacker.offset_deg * M_PI / 180.0);
  return out;
}

void Channel::Deliver(const PlanarPose& pose, int sender, std::int64_t data_tick, bool is_ego,
                      Transmission* t) const {
  t->delivered = true;
  t->true_pose = pose;
  t->noisy_pose = Noisy(pose, sender, data_tick, is_ego);
  t->stamp = data_tick;
}

void Channel::Corrupt(int sender, Transmission* t) const {
  const AttackerConfig& a = config_.attackers[t->attacker];
  if (a.kind == AttackKind::kReplay) return;  // nothing that old to resend yet: an honest message
  t->attack = a.kind;
  if (a.kind == AttackKind::kPoseOffset) t->noisy_pose = OffsetPose(t->noisy_pose, sender, a);
  if (a.kind == AttackKind::kNonFinite && a.field == "pose") {
    const double bad = a.value == "inf" ? std::numeric_limits<double>::infinity()
                                        : std::numeric_limits<double>::quiet_NaN();
    t->noisy_pose.position.x() = bad;
    t->noisy_pose.yaw = bad;
  }
}

}  // namespace codiff::sim
