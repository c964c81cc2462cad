#include "sim/attacker.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "sim/base/error.h"

namespace codiff::sim {

namespace {

// Throws "<file>: 'channel.attackers[i].<field>': expected <what>" unless `ok`.
void Require(bool ok, const std::string& file, std::size_t i, const std::string& field,
             const std::string& what) {
  if (!ok) {
    throw MakeError(file, ": 'channel.attackers[", i, "].", field, "': expected ", what);
  }
}

bool OneOf(const std::string& value, const std::vector<std::string>& allowed) {
  return std::find(allowed.begin(), allowed.end(), value) != allowed.end();
}

}  // namespace

void ValidateAttackers(const std::vector<AttackerConfig>& attackers, const std::string& file) {
  std::set<int> seen;
  for (std::size_t i = 0; i < attackers.size(); ++i) {
    const AttackerConfig& a = attackers[i];
    Require(!a.agents.empty() != (a.fraction > 0), file, i, "agents",
            "either a list of agent ids or a fraction > 0 (not both, not neither)");
    Require(a.fraction >= 0 && a.fraction <= 1, file, i, "fraction", "a probability in [0, 1]");
    for (const int id : a.agents) {
      Require(seen.insert(id).second, file, i, "agents",
              "each agent in one attacker entry only, agent " + std::to_string(id) + " repeats");
    }
    Require(a.count >= 1 && a.count <= 100, file, i, "count", "1..100 spoofed vehicles");
    Require(a.offset_m >= 0 && a.offset_m <= 1e5, file, i, "offset_m", "0..100000 m");
    Require(a.offset_deg >= 0 && a.offset_deg <= 180, file, i, "offset_deg", "0..180 degrees");
    Require(a.age_ms >= 100 && a.age_ms <= 60000, file, i, "age_ms",
            "100..60000 ms (at least one frame)");
    Require(OneOf(a.stamp, {"current", "old"}), file, i, "stamp",
            "one of current | old, got '" + a.stamp + "'");
    Require(OneOf(a.field, {"pose", "boxes", "points"}), file, i, "field",
            "one of pose | boxes | points, got '" + a.field + "'");
    Require(OneOf(a.value, {"nan", "inf"}), file, i, "value",
            "one of nan | inf, got '" + a.value + "'");
  }
}

std::string DescribeAttacker(const AttackerConfig& attacker) {
  std::string agents;
  for (const int id : attacker.agents) agents += (agents.empty() ? "" : ",") + std::to_string(id);
  return std::string(config::NameOf(attacker.kind)) + " agents " + agents;
}

}  // namespace codiff::sim
