#pragma once
// Per-run statistics of the traffic world, for the summary `codiff traffic` prints and for the
// scenario checks (density around the ego, connected vehicles within communication range).

#include <string>
#include <vector>

#include "sim/world_state.h"

namespace codiff::sim {

struct CountSummary {
  double min = 0, median = 0, max = 0;
};

class TrafficStats {
 public:
  /// `near_radius`: radius around agent 0 for the density count; `comm_range`: agent-pair range.
  TrafficStats(double near_radius, double comm_range)
      : near_radius_(near_radius), comm_range_(comm_range) {}

  void Add(const WorldState& world);

  int ticks() const { return static_cast<int>(vehicles_.size()); }
  CountSummary Vehicles() const { return Summarize(vehicles_); }
  /// Vehicles (agents' own included) within near_radius of agent 0.
  CountSummary VehiclesNearEgo() const { return Summarize(near_ego_); }
  CountSummary Agents() const { return Summarize(agents_); }
  /// Fraction of ticks in which every pair of connected vehicles was within comm_range.
  double FractionAllPairsInRange() const;
  /// Fraction of (tick, non-ego vehicle agent) samples within comm_range of the ego.
  double FractionInRangeOfEgo() const;
  double near_radius() const { return near_radius_; }
  double comm_range() const { return comm_range_; }

  /// A few human-readable lines.
  std::string Report() const;

 private:
  static CountSummary Summarize(std::vector<double> values);

  double near_radius_;
  double comm_range_;
  std::vector<double> vehicles_, near_ego_, agents_;
  int ticks_all_in_range_ = 0;
  long pairs_with_ego_ = 0, pairs_with_ego_in_range_ = 0;
};

}  // namespace codiff::sim
