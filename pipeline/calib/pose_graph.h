#pragma once
// The SE(2) agent–object pose graph of the PCM (paper §3.2, Eq. 8–12), solved with Ceres'
// Levenberg–Marquardt. Every node is a pose in the ego's LiDAR frame E (see
// pose_graph_residuals.h for frames and residuals); agent 0 is the ego and is held fixed, which
// fixes the gauge.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "pipeline/calib/se2.h"
#include "sim/base/config_io.h"

namespace codiff::pipeline::calib {

/// Agent `agent` saw object `object` at `measurement` (the box pose in its LiDAR frame).
struct ObjectObservation {
  int agent = 0;
  int object = 0;
  Pose2d measurement;
  Eigen::Vector3d sqrt_information{1.0, 1.0, 1.0};  ///< (1/σx [1/m], 1/σy [1/m], 1/σθ [1/rad])
};

/// Agent `agent`'s pose relative to the ego, X_L0_Lj, as the received poses say (Eq. 11).
struct AgentPrior {
  int agent = 1;
  Pose2d measurement;
  Eigen::Vector3d sqrt_information{1.0, 1.0, 1.0};
};

struct PoseGraph {
  std::vector<Pose2d> agents;   ///< initial X_E_Lj; agents[0] = the ego, X_E_L0, held fixed
  std::vector<Pose2d> objects;  ///< initial X_E_Ok
  std::vector<ObjectObservation> observations;
  std::vector<AgentPrior> priors;
};

/// The loss on the whitened box residuals: none (least squares), Huber or Cauchy. Named
/// none | huber | cauchy (config::EnumTable below).
enum class RobustLoss { kNone, kHuber, kCauchy };

struct PoseGraphOptions {
  int max_iterations = 1000;  ///< Levenberg–Marquardt iterations (the paper: ≤ 1000)
  RobustLoss robust_loss = RobustLoss::kHuber;  ///< on observations
  double robust_scale = 1.0;         ///< of the loss, in units of the whitened residual (σ)
  double function_tolerance = 1e-8;  ///< relative cost change: far below the boxes' noise
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-9;
};

struct PoseGraphSummary {
  bool usable = false;      ///< converged and every pose finite
  int iterations = 0;       ///< Levenberg–Marquardt iterations (successful and not)
  double initial_cost = 0;  ///< ½ Σ ρ(‖r‖²)
  double final_cost = 0;
  std::string report;           ///< Ceres' BriefReport()
  std::vector<Pose2d> agents;   ///< optimised X_E_Lj (angles wrapped to (-π, π])
  std::vector<Pose2d> objects;  ///< optimised X_E_Ok
};

/// Minimises Eq. 12. An agent or object that no edge touches keeps its initial pose.
/// @throws codiff::Error if an edge names a node that does not exist, the robust loss is unknown
///     or graph.agents is empty.
PoseGraphSummary SolvePoseGraph(const PoseGraph& graph, const PoseGraphOptions& options);

}  // namespace codiff::pipeline::calib

template <>
struct codiff::config::EnumTable<codiff::pipeline::calib::RobustLoss> {
  using Loss = codiff::pipeline::calib::RobustLoss;
  static constexpr std::array<std::pair<Loss, const char*>, 3> kNames{
      {{Loss::kNone, "none"}, {Loss::kHuber, "huber"}, {Loss::kCauchy, "cauchy"}}};
};
