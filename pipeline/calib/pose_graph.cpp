#include "pipeline/calib/pose_graph.h"

#include <ceres/ceres.h>

#include <array>

#include "pipeline/calib/pose_graph_residuals.h"
#include "sim/base/error.h"

namespace codiff::pipeline::calib {
namespace {

using Block = std::array<double, 3>;

Block ToBlock(const Pose2d& pose) { return {pose.x, pose.y, pose.theta}; }
Pose2d FromBlock(const Block& block) { return {block[0], block[1], WrapAngle(block[2])}; }

// A fresh loss each call: the problem takes ownership of what it is given.
ceres::LossFunction* MakeLoss(const PoseGraphOptions& options) {
  switch (options.robust_loss) {
    case RobustLoss::kNone:
      return nullptr;
    case RobustLoss::kHuber:
      return new ceres::HuberLoss(options.robust_scale);
    case RobustLoss::kCauchy:
      return new ceres::CauchyLoss(options.robust_scale);
  }
  return nullptr;  // unreachable: every RobustLoss is handled above
}

void CheckIndices(const PoseGraph& graph) {
  if (graph.agents.empty()) throw MakeError("SolvePoseGraph: no agents (the ego is agents[0])");
  const int agents = static_cast<int>(graph.agents.size());
  const int objects = static_cast<int>(graph.objects.size());
  for (const ObjectObservation& edge : graph.observations) {
    if (edge.agent < 0 || edge.agent >= agents || edge.object < 0 || edge.object >= objects) {
      throw MakeError("SolvePoseGraph: observation of object ", edge.object, " by agent ",
                      edge.agent, " outside the graph (", agents, " agents, ", objects,
                      " objects)");
    }
  }
  for (const AgentPrior& prior : graph.priors) {
    if (prior.agent <= 0 || prior.agent >= agents) {
      throw MakeError("SolvePoseGraph: prior on agent ", prior.agent, " outside [1, ", agents, ")");
    }
  }
}

// Whether every block the problem optimises is finite (blocks no edge touches are not checked).
bool AllFinite(const ceres::Problem& problem, const std::vector<Block>& blocks) {
  for (const Block& block : blocks) {
    if (!problem.HasParameterBlock(block.data())) continue;
    for (const double value : block) {
      if (!std::isfinite(value)) return false;
    }
  }
  return true;
}

}  // namespace

PoseGraphSummary SolvePoseGraph(const PoseGraph& graph, const PoseGraphOptions& options) {
  CheckIndices(graph);
  std::vector<Block> agents, objects;
  for (const Pose2d& pose : graph.agents) agents.push_back(ToBlock(pose));
  for (const Pose2d& pose : graph.objects) objects.push_back(ToBlock(pose));

  ceres::Problem problem;
  for (const ObjectObservation& edge : graph.observations) {  // Eq. 9, 10
    problem.AddResidualBlock(RelativePose2dError::Create(edge.measurement, edge.sqrt_information),
                             MakeLoss(options), agents[edge.agent].data(),
                             objects[edge.object].data());
  }
  for (const AgentPrior& prior : graph.priors) {  // Eq. 11
    problem.AddResidualBlock(RelativePose2dError::Create(prior.measurement, prior.sqrt_information),
                             nullptr, agents[0].data(), agents[prior.agent].data());
  }
  // The gauge: the ego stays where it is.
  if (problem.HasParameterBlock(agents[0].data())) {
    problem.SetParameterBlockConstant(agents[0].data());
  }

  PoseGraphSummary summary;
  if (problem.NumResidualBlocks() > 0) {
    ceres::Solver::Options solver_options;
    solver_options.minimizer_type = ceres::TRUST_REGION;
    solver_options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
    // Objects are independent given the agents: eliminate them (Schur complement) and solve the
    // small dense system of the agents, as bundle adjustment does with its points.
    solver_options.linear_solver_type = ceres::DENSE_SCHUR;
    solver_options.max_num_iterations = options.max_iterations;
    solver_options.function_tolerance = options.function_tolerance;
    solver_options.gradient_tolerance = options.gradient_tolerance;
    solver_options.parameter_tolerance = options.parameter_tolerance;
    solver_options.num_threads = 1;
    solver_options.logging_type = ceres::SILENT;
    ceres::Solver::Summary ceres_summary;
    ceres::Solve(solver_options, &problem, &ceres_summary);
    summary.usable = ceres_summary.termination_type == ceres::CONVERGENCE &&
                     ceres_summary.IsSolutionUsable() && AllFinite(problem, agents) &&
                     AllFinite(problem, objects);
    summary.iterations = ceres_summary.num_successful_steps + ceres_summary.num_unsuccessful_steps;
    summary.initial_cost = ceres_summary.initial_cost;
    summary.final_cost = ceres_summary.final_cost;
    summary.report = ceres_summary.BriefReport();
  } else {
    summary.usable = true;
    summary.report = "empty pose graph: nothing to solve";
  }
  for (const Block& block : agents) summary.agents.push_back(FromBlock(block));
  for (const Block& block : objects) summary.objects.push_back(FromBlock(block));
  return summary;
}

}  // namespace codiff::pipeline::calib
