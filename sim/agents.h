#pragma once
// Which vehicles are connected agents, tick by tick.
//
// Slots 0..K-1 hold the connected vehicles (slot 0 is the ego). After the warm-up the slots are
// filled once: the ego uniformly at random (seeded) among eligible vehicles, then
//   selection "cluster": the other slots with the ego's nearest eligible vehicles, preferring those
//                        in range that drive the ego's way (the OPV2V-like case of CAVs that see
//                        each other and stay together), or
//   selection "random":  uniformly at random among the rest.
// Replacement policy, applied every tick before the state is reported:
//   a slot whose vehicle has left the network is refilled — the ego with the eligible vehicle
//   nearest to where the old ego was, other slots by the selection rule relative to the ego;
//   with replacement "out_of_range" a non-ego slot is also refilled once its vehicle is farther
//   than comm_range / 2 from the ego (so that every pair of agents stays within comm_range), but
//   only by a vehicle inside that radius: with none there, the drifting vehicle keeps its slot.
//   A vacant slot (its vehicle left, no candidate) stays empty until one appears.
// With agents.ids the slots hold those vehicles (SUMO ids, the ego first) from tick 0 on,
// whatever their class, and are never refilled (a scene's connected vehicles, sim/typology.h).

#include <cstdint>
#include <string>
#include <vector>

#include "sim/base/random.h"
#include "sim/scenario.h"
#include "sim/world_state.h"

namespace codiff::sim {

class AgentSelector {
 public:
  AgentSelector(const AgentsConfig& config, std::int64_t seed, std::string scenario_file);

  /// Updates the slots for the actors of this tick (sorted by id) and returns the vehicle agents
  /// with their true LiDAR poses, by slot.
  /// @throws codiff::Error on the first call if fewer eligible vehicles exist than slots.
  std::vector<Agent> Update(const std::vector<Actor>& actors);

  /// How many times a slot was refilled after the initial selection.
  int replacements() const { return replacements_; }

 private:
  bool Eligible(const Actor& actor) const;
  void SelectInitial(const std::vector<Actor>& actors, const std::vector<const Actor*>& eligible);
  /// agents.ids: the named vehicles, slot by slot. @throws codiff::Error for one not on the road.
  void SelectNamed(const std::vector<Actor>& actors);
  /// The replacement policy's refills, after the first tick.
  void Refill(const std::vector<Actor>& actors, const std::vector<const Actor*>& eligible);
  /// The free vehicle nearest to `near`, preferring those within comm_range that drive the
  /// ego's way (ties: lowest id); a random one when !nearest. `ego` may be null.
  const Actor* Candidate(const std::vector<const Actor*>& free, const Actor* ego,
                         const Eigen::Vector3d& near, bool nearest);

  AgentsConfig config_;
  std::string file_;
  std::vector<ActorClass> classes_;
  Rng rng_;
  std::vector<std::string> slots_;  ///< actor id per slot; empty = vacant
  Eigen::Vector3d last_ego_position_ = Eigen::Vector3d::Zero();
  bool initialised_ = false;
  int replacements_ = 0;
};

/// The LiDAR pose X_W_L of a sensor mounted on `actor` (mount in the vehicle frame, z above
/// ground).
PlanarPose MountedLidarPose(const Actor& actor, const MountConfig& mount);

}  // namespace codiff::sim
