#pragma once
// Ground truth for one ego at one frame: every actor whose box lies inside the evaluation range of
// the ego's true LiDAR frame (all 8 corners in x and y, as OpenCOOD), with the points each agent's
// sweep put on it and a visible flag (>= min_points from at least one agent within communication
// range). The ego's own vehicle is not an object to detect.

#include <vector>

#include "pipeline/frames.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

struct GroundTruthBox {
  int uid = 0;
  sim::ActorClass cls = sim::ActorClass::kCar;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  ///< in the ego's LiDAR frame
  Eigen::Vector3d size = Eigen::Vector3d::Zero();    ///< l, w, h
  double yaw = 0.0;                                  ///< in the ego's LiDAR frame
  std::vector<int> points_per_agent;                 ///< same order as frame.agents
  bool visible = false;
  double distance = 0.0;  ///< m, planar, from the ego's LiDAR
};

/// @param ego_index index into frame.agents. @param comm_range m (0 = every agent counts).
std::vector<GroundTruthBox> GroundTruth(const CooperativeFrame& frame, std::size_t ego_index,
                                        const sim::EvaluationConfig& config,
                                        double comm_range = 0.0);

}  // namespace codiff::pipeline
