#pragma once
// Faulty and adversarial agents of the communication channel (`channel.attackers` in a scenario):
// which agents lie in their messages to the ego, how, and how strongly. The channel
// (sim/channel.h) applies what concerns the pose and the time stamp; what concerns the message's
// content (boxes, points) is applied by the receiving pipeline (pipeline/cooperative/attacks.h),
// which holds the detections and sweeps. Every draw comes from the channel's seeded streams.
//
//   channel:
//     attackers:
//       - {agents: [1], kind: ghost, count: 5}
//       - {fraction: 0.25, kind: pose_offset, offset_m: 5, offset_deg: 5}
//
// Kinds (the fields that set their strength; the others are ignored):
//   ghost        `count` spoofed vehicles per message, placed on road the ego sees free (not on
//                any vehicle, within 45 m of the ego): boxes for late fusion, and a box-shaped
//                cluster of points on the faces the attacker's sensor would see, for early fusion;
//   pose_offset  the reported pose moved by `offset_m` (in a direction drawn once per run and
//                agent) and turned by `offset_deg`: the same lie every message;
//   replay       the message of `age_ms` ago (boxes, points and the pose then reported) resent,
//                stamped with the current tick (`stamp: current`) or its own (`stamp: old`);
//                until data that old exists the agent sends honestly;
//   nonfinite    `value` (nan | inf) in the `field`: pose (x and yaw), boxes (every box centre)
//                or points (every 10th point).

#include <cstdint>
#include <string>
#include <vector>

#include "sim/base/config_io.h"

namespace codiff::sim {

/// What an attacker does to its messages (named ghost | pose_offset | replay | nonfinite).
enum class AttackKind { kGhost, kPoseOffset, kReplay, kNonFinite };

struct AttackerConfig {
  /// Attacking agents by id (vehicles 1.., RSUs -1..); or, when empty, every agent other than
  /// the receiving ego is an attacker with probability `fraction` (drawn once per run and agent).
  std::vector<int> agents;
  double fraction = 0.0;
  AttackKind kind = AttackKind::kGhost;  ///< required
  int count = 5;                         ///< ghost: spoofed vehicles per message, 1..100
  double offset_m = 5.0;                 ///< pose_offset: m, 0..100000
  double offset_deg = 5.0;               ///< pose_offset: degrees, 0..180
  double age_ms = 1000.0;                ///< replay: how old the resent message is, 100..60000 ms
  std::string stamp = "current";         ///< replay: current | old
  std::string field = "pose";            ///< nonfinite: pose | boxes | points
  std::string value = "nan";             ///< nonfinite: nan | inf
  template <class A>
  void Serialize(A* a) {
    a->Visit("agents", &agents);
    a->Visit("fraction", &fraction);
    a->Visit("kind", &kind, config::Presence::kRequired);
    a->Visit("count", &count);
    a->Visit("offset_m", &offset_m);
    a->Visit("offset_deg", &offset_deg);
    a->Visit("age_ms", &age_ms);
    a->Visit("stamp", &stamp);
    a->Visit("field", &field);
    a->Visit("value", &value);
  }
};

/// Checks every attacker: a known kind, either `agents` (distinct ids, each in one entry only)
/// or a `fraction` in (0, 1], strengths in range.
/// @throws codiff::Error "<file>: 'channel.attackers[i].<field>': expected ...".
void ValidateAttackers(const std::vector<AttackerConfig>& attackers, const std::string& file);

/// An attacker as the reports name it: its kind and the agents it attacks, "ghost agents 1,2".
/// The run's description and its settings both print it.
std::string DescribeAttacker(const AttackerConfig& attacker);

}  // namespace codiff::sim

template <>
struct codiff::config::EnumTable<codiff::sim::AttackKind> {
  using Kind = codiff::sim::AttackKind;
  static constexpr std::array<std::pair<Kind, const char*>, 4> kNames{
      {{Kind::kGhost, "ghost"},
       {Kind::kPoseOffset, "pose_offset"},
       {Kind::kReplay, "replay"},
       {Kind::kNonFinite, "nonfinite"}}};
};
