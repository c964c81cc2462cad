#pragma once
// One cooperative frame: every agent's sweep and true pose at one tick, and the actors of the
// world — the unit both modes share: the online mode builds it from the simulation, the offline
// mode reads it from an OPV2V-format dataset (pipeline/opv2v.h). World frame W of sim/.

#include <cstdint>
#include <string>
#include <vector>

#include "lidar/point_cloud.h"
#include "sim/world_state.h"

namespace codiff::pipeline {

struct AgentFrame {
  int id = 0;  ///< 0 = ego; vehicles 0..K-1, RSUs negative
  sim::AgentKind kind = sim::AgentKind::kVehicle;
  int actor_uid = -1;       ///< the vehicle carrying it (-1 for RSUs)
  sim::PlanarPose lidar;    ///< true X_W_L
  sim::PlanarPose vehicle;  ///< true pose of the carrier on the ground (box centre, z = ground)
  double speed = 0.0;       ///< m/s
  lidar::PointCloud cloud;  ///< in L
};

struct CooperativeFrame {
  std::int64_t tick = 0;
  double time = 0.0;
  std::vector<AgentFrame> agents;  ///< vehicles by id, then RSUs
  /// Every actor when the source knows them all (simulation, codiff datasets); for a foreign
  /// OPV2V dataset, those some agent's file lists.
  std::vector<sim::Actor> actors;
  /// Scanned only as the past of a later evaluated tick (what a delayed message carries):
  /// consumers keep it as history and do not evaluate it (SimulatedFrames' history_ticks).
  bool history_only = false;

  const AgentFrame* FindAgent(int id) const;
  /// The index in `agents` of the agent with this id. @throws codiff::Error naming `what` if none.
  std::size_t IndexOfAgent(int id, const std::string& what) const;
};

/// The frame of a simulated tick; `clouds[i]` is the sweep of `world.agents[i]`.
CooperativeFrame MakeFrame(const sim::WorldState& world, std::vector<lidar::PointCloud> clouds);

}  // namespace codiff::pipeline
