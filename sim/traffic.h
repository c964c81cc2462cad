#pragma once
// The traffic world: SUMO stepping a scenario at 10 Hz and reporting a WorldState per tick.
//
//   Traffic traffic(scenario, seed);        // network + routes (cached), SUMO, warm-up
//   for (int i = 0; i < n; ++i) {
//     const WorldState& world = traffic.Step();  // one tick: actors, agents, true poses
//   }

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "sim/agents.h"
#include "sim/scenario.h"
#include "sim/sumo_inputs.h"
#include "sim/sumo_session.h"
#include "sim/typology.h"
#include "sim/world_state.h"

namespace codiff::sim {

struct TrafficOptions {
  std::int64_t seed = -1;  ///< overrides the scenario's random_seed when >= 0
  std::string cache_dir;   ///< generated SUMO files; empty = DefaultCacheDir()
};

class Traffic {
 public:
  /// Prepares the SUMO inputs, starts SUMO with the scenario's backend and simulates the warm-up.
  /// @throws codiff::Error if a tool or SUMO fails, an RSU's junction does not exist, or no
  ///         vehicle is in the network after the warm-up.
  explicit Traffic(const Scenario& scenario, const TrafficOptions& options = {});
  ~Traffic();
  Traffic(const Traffic&) = delete;
  Traffic& operator=(const Traffic&) = delete;

  /// Advances one step and returns the world. Tick 0 is the first step after the warm-up, where
  /// the connected vehicles are chosen.
  /// @throws codiff::Error if SUMO fails, or on tick 0 if too few eligible vehicles exist.
  const WorldState& Step();

  const Scenario& scenario() const { return scenario_; }
  std::int64_t seed() const { return seed_; }
  const SumoInputs& inputs() const { return inputs_; }
  const AgentSelector& agent_selector() const { return selector_; }
  /// The static road network (lanes, sidewalks, junctions, polygons) SUMO loaded, with a
  /// closed-loop scene's buildings.
  const RoadGeometry& roads() const { return roads_; }
  /// The closed-loop scene (scenario drive.typology), or null.
  const Typology* typology() const { return typology_.get(); }
  /// Collisions SUMO detected in the last step (a closed-loop scene checks for them).
  const std::vector<SumoCollision>& collisions() const { return collisions_; }
  /// The simulation, for the closed loop's control calls (codiff drive sets the ego's speed).
  SumoSession& session() { return *session_; }

 private:
  /// Steps through demand.warmup, with a progress bar on stderr from 3000 steps on.
  void WarmUp();
  std::vector<Actor> ReadActors();
  int UidOf(const std::string& vehicle_id);

  Scenario scenario_;
  std::int64_t seed_;
  SumoInputs inputs_;
  std::unique_ptr<SumoSession> session_;
  AgentSelector selector_;
  RoadGeometry roads_;
  std::unique_ptr<Typology> typology_;
  std::vector<SumoCollision> collisions_;
  std::vector<Agent> rsus_;
  WorldState world_;
  std::int64_t next_tick_ = 0;
  int next_uid_ = 0;
  std::map<std::string, int> uids_;  ///< vehicle id -> uid, for vehicles still in the network
};

/// Turns one SUMO sample into an actor (box centre, yaw, velocity in W).
/// @throws codiff::Error if the vehicle's class is not one codiff models.
Actor ActorFromSumo(const SumoVehicleSample& sample, const SumoVehicleInfo& info);

}  // namespace codiff::sim
