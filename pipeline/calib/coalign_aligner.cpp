// CoAlign-style aligner: every sender's boxes go into the ego frame with the received poses; boxes
// of different agents within coalign_cluster_radius of a seed box form a landmark (one hop: each
// seed takes, from every other agent, its nearest unclustered box within the radius, and
// clusters are not merged transitively); one agent–landmark pose graph with the ego fixed and no
// agent priors; with ≤ 3 landmarks every sender keeps its received pose, as CoAlign does.
// Landmarks are counted in the part of the graph connected to the ego; senders outside it
// cannot be placed relative to the ego and keep their received poses.

#include <algorithm>
#include <cmath>

#include "pipeline/calib/aligner_common.h"
#include "sim/base/stopwatch.h"

namespace codiff::pipeline::calib {
namespace {

struct Member {
  int agent = 0;
  int box = 0;
};
using Cluster = std::vector<Member>;

// One-hop clusters with at least two agents, seeds taken in message and box order.
std::vector<Cluster> ClusterOneHop(const std::vector<std::vector<Pose2d>>& boxes_e, double radius) {
  std::vector<std::vector<bool>> taken;
  taken.reserve(boxes_e.size());
  for (const auto& boxes : boxes_e) taken.emplace_back(boxes.size(), false);
  std::vector<Cluster> clusters;
  for (int a = 0; a < static_cast<int>(boxes_e.size()); ++a) {
    for (int b = 0; b < static_cast<int>(boxes_e[a].size()); ++b) {
      if (taken[a][b]) continue;
      taken[a][b] = true;
      Cluster cluster{{a, b}};
      for (int c = 0; c < static_cast<int>(boxes_e.size()); ++c) {
        if (c == a) continue;
        int nearest = -1;
        double best = radius;
        for (int d = 0; d < static_cast<int>(boxes_e[c].size()); ++d) {
          const double distance = Distance(boxes_e[a][b], boxes_e[c][d]);
          if (taken[c][d] || distance > best) continue;
          best = distance;
          nearest = d;
        }
        if (nearest < 0) continue;
        taken[c][nearest] = true;
        cluster.push_back({c, nearest});
      }
      if (cluster.size() >= 2) clusters.push_back(std::move(cluster));
    }
  }
  return clusters;
}

// Which agents and clusters are connected to the ego through shared clusters.
std::vector<bool> ConnectedToEgo(const std::vector<Cluster>& clusters, int agents,
                                 std::vector<bool>* cluster_connected) {
  std::vector<bool> agent_connected(agents, false);
  agent_connected[0] = true;
  cluster_connected->assign(clusters.size(), false);
  for (bool grew = true; grew;) {
    grew = false;
    for (std::size_t k = 0; k < clusters.size(); ++k) {
      if ((*cluster_connected)[k]) continue;
      bool touches = false;
      for (const Member& member : clusters[k]) touches = touches || agent_connected[member.agent];
      if (!touches) continue;
      (*cluster_connected)[k] = grew = true;
      for (const Member& member : clusters[k]) agent_connected[member.agent] = true;
    }
  }
  return agent_connected;
}

// Landmark poses start at the members' mean centre and the seed's yaw.
PoseGraph BuildGraph(const PlanarScene& scene, const std::vector<std::vector<Pose2d>>& boxes_e,
                     const std::vector<Cluster>& clusters, const std::vector<bool>& use_cluster) {
  PoseGraph graph;
  for (const PlanarAgent& agent : scene.agents) graph.agents.push_back(agent.received_e);
  for (std::size_t k = 0; k < clusters.size(); ++k) {
    if (!use_cluster[k]) continue;
    const int object = static_cast<int>(graph.objects.size());
    Pose2d initial{0.0, 0.0, boxes_e[clusters[k][0].agent][clusters[k][0].box].theta};
    for (const Member& member : clusters[k]) {
      initial.x += boxes_e[member.agent][member.box].x / static_cast<double>(clusters[k].size());
      initial.y += boxes_e[member.agent][member.box].y / static_cast<double>(clusters[k].size());
      const PlanarAgent& agent = scene.agents[member.agent];
      graph.observations.push_back(
          {member.agent, object, agent.boxes[member.box], agent.sqrt_information[member.box]});
    }
    graph.objects.push_back(initial);
  }
  return graph;
}

// The (ego box, sender box) pairs of the used clusters, scored exp(−dis) in E.
void ReportMatches(const std::vector<std::vector<Pose2d>>& boxes_e,
                   const std::vector<Cluster>& clusters, const std::vector<bool>& use_cluster,
                   CalibrationResult* result) {
  for (std::size_t k = 0; k < clusters.size(); ++k) {
    if (!use_cluster[k] || clusters[k][0].agent != 0) continue;  // the ego seeds its clusters
    const Member& ego = clusters[k][0];
    for (const Member& member : clusters[k]) {
      if (member.agent == 0) continue;
      AgentCalibration& agent = result->agents[member.agent];
      agent.matches.emplace_back(ego.box, member.box);
      agent.similarities.push_back(
          std::exp(-Distance(boxes_e[0][ego.box], boxes_e[member.agent][member.box])));
    }
  }
}

class CoAlignAligner final : public Aligner {
 public:
  explicit CoAlignAligner(const CalibrationConfig& config) : config_(config) {}
  AlignerKind kind() const override { return AlignerKind::kCoAlign; }

  CalibrationResult Calibrate(const std::vector<AgentMessage>& messages) const override {
    const Stopwatch watch;
    CalibrationResult result = StartResult(messages, config_);
    const PlanarScene scene = ToPlanarScene(messages);
    std::vector<Pose2d> estimates_e;
    for (const PlanarAgent& agent : scene.agents) estimates_e.push_back(agent.received_e);
    if (result.agents[0].fallback == Fallback::kNone) Solve(scene, &result, &estimates_e);
    FinishResult(scene, estimates_e, &result);
    result.milliseconds = watch.Milliseconds();
    return result;
  }

 private:
  void Solve(const PlanarScene& scene, CalibrationResult* result,
             std::vector<Pose2d>* estimates_e) const {
    std::vector<std::vector<Pose2d>> boxes_e(scene.agents.size());  // invalid senders: none
    for (std::size_t j = 0; j < scene.agents.size(); ++j) {
      if (result->agents[j].fallback != Fallback::kInvalidMessage) {
        boxes_e[j] = BoxesInEgoFrame(scene.agents[j].received_e, scene.agents[j].boxes);
      }
    }
    const std::vector<Cluster> clusters = ClusterOneHop(boxes_e, config_.coalign_cluster_radius);
    std::vector<bool> use_cluster;
    const std::vector<bool> connected =
        ConnectedToEgo(clusters, static_cast<int>(scene.agents.size()), &use_cluster);
    ReportMatches(boxes_e, clusters, use_cluster, result);
    const int landmarks =
        static_cast<int>(std::count(use_cluster.begin(), use_cluster.end(), true));
    for (std::size_t j = 1; j < result->agents.size(); ++j) {
      AgentCalibration& agent = result->agents[j];
      if (agent.fallback != Fallback::kNone) continue;
      if (landmarks <= 3) {
        MarkFallback(Fallback::kTooFewMatches,
                     std::to_string(landmarks) + " landmarks linked to the ego (need > 3)", &agent);
      } else if (!connected[j]) {
        MarkFallback(Fallback::kTooFewMatches, "no landmark links it to the ego", &agent);
      }
    }
    if (landmarks <= 3) return;
    const PoseGraphSummary summary = SolvePoseGraph(
        BuildGraph(scene, boxes_e, clusters, use_cluster), ToPoseGraphOptions(config_));
    result->iterations += summary.iterations;
    result->solver_report = summary.report;
    for (std::size_t j = 1; j < result->agents.size(); ++j) {
      if (result->agents[j].fallback != Fallback::kNone) continue;
      if (!summary.usable) {
        MarkFallback(Fallback::kSolverFailure, summary.report, &result->agents[j]);
      } else {
        (*estimates_e)[j] = summary.agents[j];
      }
    }
  }

  CalibrationConfig config_;
};

}  // namespace

std::unique_ptr<Aligner> MakeCoAlignAligner(const CalibrationConfig& config) {
  return std::make_unique<CoAlignAligner>(config);
}

}  // namespace codiff::pipeline::calib
