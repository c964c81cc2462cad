// The shared back end of the pcm and roco aligners (declared in aligner_common.h): matches to
// the ego → one agent–object pose graph → plausibility checks.

#include <cmath>
#include <map>
#include <sstream>

#include "pipeline/calib/aligner_common.h"
#include "sim/base/stopwatch.h"

namespace codiff::pipeline::calib {
namespace {

// Matches every valid sender to the ego with its current estimate; marks too few / degenerate.
void MatchRound(const PlanarScene& scene, const std::vector<Pose2d>& estimates_e,
                const CalibrationConfig& config, const BoxMatcher& matcher,
                CalibrationResult* result) {
  const std::vector<Pose2d>& ego_boxes = scene.agents[0].boxes;  // E = L0
  for (std::size_t j = 1; j < result->agents.size(); ++j) {
    AgentCalibration& agent = result->agents[j];
    if (agent.fallback == Fallback::kInvalidMessage) continue;
    MarkFallback(Fallback::kNone, "", &agent);
    const BoxMatches matches =
        matcher(ego_boxes, BoxesInEgoFrame(estimates_e[j], scene.agents[j].boxes));
    agent.matches = matches.pairs;
    agent.similarities = matches.similarities;
    const int count = static_cast<int>(matches.pairs.size());
    const double spread = MatchedSpread(ego_boxes, matches.pairs);
    if (count < config.min_matches) {
      MarkFallback(
          Fallback::kTooFewMatches,
          std::to_string(count) + " matches < min_matches " + std::to_string(config.min_matches),
          &agent);
    } else if (spread < config.min_spread_m) {
      std::ostringstream reason;
      reason << "matched objects nearly collinear: spread " << spread << " m < min_spread_m "
             << config.min_spread_m << " m";
      MarkFallback(Fallback::kDegenerateGeometry, reason.str(), &agent);
    }
  }
}

// Objects = the ego boxes matched by any calibrating sender; the ego and each such sender
// observe them; each sender has a prior from its received pose (Eq. 8–12).
PoseGraph BuildGraph(const PlanarScene& scene, const std::vector<Pose2d>& estimates_e,
                     const CalibrationConfig& config, const CalibrationResult& result) {
  PoseGraph graph;
  graph.agents = estimates_e;
  const PlanarAgent& ego = scene.agents[0];
  std::map<int, int> object_of_ego_box;
  const Eigen::Vector3d prior_sqrt_information(1.0 / config.prior_sigma_t,
                                               1.0 / config.prior_sigma_t,
                                               1.0 / (config.prior_sigma_r_deg * M_PI / 180.0));
  for (std::size_t j = 1; j < result.agents.size(); ++j) {
    if (result.agents[j].fallback != Fallback::kNone) continue;
    for (const auto& [p, q] : result.agents[j].matches) {
      auto [it, added] = object_of_ego_box.emplace(p, static_cast<int>(graph.objects.size()));
      if (added) {
        graph.objects.push_back(ego.boxes[p]);  // X_E_O = X_L0_O: E is the ego's frame
        graph.observations.push_back({0, it->second, ego.boxes[p], ego.sqrt_information[p]});
      }
      const PlanarAgent& sender = scene.agents[j];
      graph.observations.push_back(
          {static_cast<int>(j), it->second, sender.boxes[q], sender.sqrt_information[q]});
    }
    graph.priors.push_back(
        {static_cast<int>(j), scene.agents[j].received_e, prior_sqrt_information});
  }
  return graph;
}

// Marks senders whose solution moved too far from the received pose; returns how many.
int MarkImplausible(const PlanarScene& scene, const PoseGraphSummary& summary,
                    const CalibrationConfig& config, CalibrationResult* result) {
  int marked = 0;
  for (std::size_t j = 1; j < result->agents.size(); ++j) {
    if (result->agents[j].fallback != Fallback::kNone) continue;
    const Pose2d& received = scene.agents[j].received_e;
    const double metres = Distance(summary.agents[j], received);
    const double degrees =
        std::abs(WrapAngle(summary.agents[j].theta - received.theta)) * 180.0 / M_PI;
    if (metres > config.max_correction_m || degrees > config.max_correction_deg) {
      std::ostringstream reason;
      reason << "correction " << metres << " m / " << degrees << " deg beyond "
             << config.max_correction_m << " m / " << config.max_correction_deg << " deg";
      MarkFallback(Fallback::kImplausibleCorrection, reason.str(), &result->agents[j]);
      ++marked;
    }
  }
  return marked;
}

// Solves over the calibrating senders; re-solves without any sender whose correction is
// implausible, so that it cannot drag the others. Updates `estimates_e` of those that remain.
void SolveRound(const PlanarScene& scene, const CalibrationConfig& config,
                CalibrationResult* result, std::vector<Pose2d>* estimates_e) {
  for (;;) {
    const PoseGraph graph = BuildGraph(scene, *estimates_e, config, *result);
    if (graph.priors.empty()) return;  // no sender left to calibrate
    const PoseGraphSummary summary = SolvePoseGraph(graph, ToPoseGraphOptions(config));
    result->iterations += summary.iterations;
    result->solver_report = summary.report;
    if (!summary.usable) {
      for (std::size_t j = 1; j < result->agents.size(); ++j) {
        if (result->agents[j].fallback != Fallback::kNone) continue;
        MarkFallback(Fallback::kSolverFailure, summary.report, &result->agents[j]);
      }
      return;
    }
    if (MarkImplausible(scene, summary, config, result) > 0) continue;
    for (std::size_t j = 1; j < result->agents.size(); ++j) {
      if (result->agents[j].fallback == Fallback::kNone) (*estimates_e)[j] = summary.agents[j];
    }
    return;
  }
}

}  // namespace

CalibrationResult MatchAndSolve(const std::vector<AgentMessage>& messages,
                                const CalibrationConfig& config, const BoxMatcher& matcher) {
  const Stopwatch watch;
  CalibrationResult result = StartResult(messages, config);
  const PlanarScene scene = ToPlanarScene(messages);
  std::vector<Pose2d> estimates_e;
  for (const PlanarAgent& agent : scene.agents) estimates_e.push_back(agent.received_e);
  if (result.agents[0].fallback == Fallback::kNone) {
    for (int round = 0; round <= config.rematch_rounds; ++round) {
      MatchRound(scene, estimates_e, config, matcher, &result);  // Eq. 2–7, agent by agent
      SolveRound(scene, config, &result, &estimates_e);          // Eq. 8–12, all agents at once
    }
  }
  FinishResult(scene, estimates_e, &result);
  result.milliseconds = watch.Milliseconds();
  return result;
}

}  // namespace codiff::pipeline::calib
