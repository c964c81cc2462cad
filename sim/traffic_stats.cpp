#include "sim/traffic_stats.h"

#include <algorithm>
#include <cstdio>

namespace codiff::sim {

void TrafficStats::Add(const WorldState& world) {
  vehicles_.push_back(static_cast<double>(world.actors.size()));
  agents_.push_back(static_cast<double>(world.agents.size()));
  std::vector<Eigen::Vector2d> cavs;
  for (const Agent& a : world.agents) {
    if (a.kind == AgentKind::kVehicle) cavs.emplace_back(a.lidar.position.head<2>());
  }
  const Agent* ego = world.agents.empty() ? nullptr : &world.agents.front();
  int near = 0;
  if (ego != nullptr) {
    for (const Actor& actor : world.actors) {
      if ((actor.center.head<2>() - ego->lidar.position.head<2>()).norm() <= near_radius_) ++near;
    }
  }
  near_ego_.push_back(near);
  bool all_in_range = true;
  for (std::size_t i = 0; i < cavs.size(); ++i) {
    for (std::size_t j = i + 1; j < cavs.size(); ++j) {
      const bool in_range = (cavs[i] - cavs[j]).norm() <= comm_range_;
      all_in_range = all_in_range && in_range;
      if (i == 0) {
        ++pairs_with_ego_;
        pairs_with_ego_in_range_ += in_range ? 1 : 0;
      }
    }
  }
  ticks_all_in_range_ += all_in_range ? 1 : 0;
}

double TrafficStats::FractionAllPairsInRange() const {
  return vehicles_.empty() ? 0.0 : static_cast<double>(ticks_all_in_range_) / vehicles_.size();
}

double TrafficStats::FractionInRangeOfEgo() const {
  return pairs_with_ego_ == 0 ? 0.0
                              : static_cast<double>(pairs_with_ego_in_range_) / pairs_with_ego_;
}

CountSummary TrafficStats::Summarize(std::vector<double> values) {
  if (values.empty()) return {};
  std::sort(values.begin(), values.end());
  const std::size_t n = values.size();
  const double median = n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
  return {values.front(), median, values.back()};
}

std::string TrafficStats::Report() const {
  char buffer[512];
  const CountSummary v = Vehicles();
  const CountSummary n = VehiclesNearEgo();
  const CountSummary a = Agents();
  std::snprintf(buffer, sizeof(buffer),
                "ticks                               %d\n"
                "vehicles per tick  min/median/max   %.0f / %.1f / %.0f\n"
                "within %3.0f m of agent 0           %.0f / %.1f / %.0f\n"
                "agents per tick    min/median/max   %.0f / %.1f / %.0f\n"
                "CAV pairs within %.0f m of the ego  %.1f %% of samples\n"
                "ticks with all CAV pairs <= %.0f m  %.1f %%\n",
                ticks(), v.min, v.median, v.max, near_radius_, n.min, n.median, n.max, a.min,
                a.median, a.max, comm_range_, 100.0 * FractionInRangeOfEgo(), comm_range_,
                100.0 * FractionAllPairsInRange());
  return buffer;
}

}  // namespace codiff::sim
