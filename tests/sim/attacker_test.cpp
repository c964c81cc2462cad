// The attackers' schema: strict YAML (unknown keys, wrong types), validated ranges, and errors
// that name the field.
#include "sim/attacker.h"

#include <gtest/gtest.h>

#include "sim/base/error.h"
#include "sim/scenario.h"

namespace codiff::sim {
namespace {

// The error of reading and validating `yaml` as a channel: block, or "" when it is accepted.
std::string ErrorOf(const std::string& yaml) {
  try {
    const ChannelConfig c = config::ReadConfigText<ChannelConfig>(yaml, "s.yaml");
    ValidateChannel(c, "s.yaml");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Attackers, DefaultsAndAFullEntryRoundTrip) {
  const ChannelConfig c = config::ReadConfigText<ChannelConfig>(
      "attackers:\n  - {agents: [1], kind: ghost}\n  - {fraction: 0.5, kind: replay, "
      "age_ms: 500, stamp: old}\n",
      "s.yaml");
  ASSERT_EQ(c.attackers.size(), 2u);
  EXPECT_EQ(c.attackers[0].count, 5);
  EXPECT_EQ(c.attackers[0].offset_m, 5.0);
  EXPECT_EQ(c.attackers[0].offset_deg, 5.0);
  EXPECT_EQ(c.attackers[1].stamp, "old");
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], kind: ghost}\n"), "");
  // The effective YAML reads back to the same entries.
  const std::string yaml = config::YamlWriter::WriteStruct(c);
  const ChannelConfig back = config::ReadConfigText<ChannelConfig>(yaml, "back.yaml");
  ASSERT_EQ(back.attackers.size(), 2u);
  EXPECT_EQ(back.attackers[1].age_ms, 500.0);
  EXPECT_EQ(back.attackers[1].fraction, 0.5);
  EXPECT_EQ(back.attackers[0].agents, std::vector<int>{1});
}

TEST(Attackers, AreDescribedByTheirKindAndAgents) {
  AttackerConfig a;
  a.kind = AttackKind::kPoseOffset;
  a.agents = {1, -1};
  EXPECT_EQ(DescribeAttacker(a), "pose_offset agents 1,-1");
}

TEST(Attackers, ErrorsNameTheField) {
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], kind: ghosts}\n"),
            "s.yaml:2: 'attackers[0].kind': expected ghost | pose_offset | replay | "
            "nonfinite, got 'ghosts'");
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], kind: ghost, count: 0}\n"),
            "s.yaml: 'channel.attackers[0].count': expected 1..100 spoofed vehicles");
  EXPECT_EQ(ErrorOf("attackers:\n  - {kind: ghost}\n"),
            "s.yaml: 'channel.attackers[0].agents': expected either a list of agent ids or a "
            "fraction > 0 (not both, not neither)");
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], fraction: 0.2, kind: ghost}\n"),
            "s.yaml: 'channel.attackers[0].agents': expected either a list of agent ids or a "
            "fraction > 0 (not both, not neither)");
  EXPECT_EQ(ErrorOf("attackers:\n  - {fraction: 1.5, kind: ghost}\n"),
            "s.yaml: 'channel.attackers[0].fraction': expected a probability in [0, 1]");
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], kind: ghost}\n  - {agents: [2, 1], kind: "
                    "replay}\n"),
            "s.yaml: 'channel.attackers[1].agents': expected each agent in one attacker entry "
            "only, agent 1 repeats");
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], kind: pose_offset, offset_m: 2e5}\n"),
            "s.yaml: 'channel.attackers[0].offset_m': expected 0..100000 m");
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], kind: pose_offset, offset_deg: -1}\n"),
            "s.yaml: 'channel.attackers[0].offset_deg': expected 0..180 degrees");
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], kind: replay, age_ms: 50}\n"),
            "s.yaml: 'channel.attackers[0].age_ms': expected 100..60000 ms (at least one frame)");
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], kind: replay, stamp: later}\n"),
            "s.yaml: 'channel.attackers[0].stamp': expected one of current | old, got 'later'");
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], kind: nonfinite, field: speed}\n"),
            "s.yaml: 'channel.attackers[0].field': expected one of pose | boxes | points, got "
            "'speed'");
  EXPECT_EQ(ErrorOf("attackers:\n  - {agents: [1], kind: nonfinite, value: zero}\n"),
            "s.yaml: 'channel.attackers[0].value': expected one of nan | inf, got 'zero'");
}

TEST(Attackers, StrictYaml) {
  EXPECT_NE(ErrorOf("attackers:\n  - {agents: [1], kind: ghost, strength: 3}\n")
                .find("unknown key 'attackers[0].strength'"),
            std::string::npos)
      << ErrorOf("attackers:\n  - {agents: [1], kind: ghost, strength: 3}\n");
  EXPECT_NE(ErrorOf("attackers:\n  - {agents: [1]}\n").find("missing required key"),
            std::string::npos);
  EXPECT_NE(ErrorOf("attackers:\n  - {agents: [1], kind: ghost, count: many}\n")
                .find("'attackers[0].count': expected an integer"),
            std::string::npos);
}

}  // namespace
}  // namespace codiff::sim
