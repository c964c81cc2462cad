#include "pipeline/calib/box_graph.h"

#include <algorithm>
#include <cmath>

#include "pipeline/calib/hungarian.h"

namespace codiff::pipeline::calib {

std::vector<int> InitialAssociation(const std::vector<Pose2d>& ego_boxes,
                                    const std::vector<Pose2d>& agent_boxes, double tau2) {
  std::vector<int> association(ego_boxes.size(), -1);
  for (std::size_t p = 0; p < ego_boxes.size(); ++p) {
    double best = tau2;
    for (std::size_t q = 0; q < agent_boxes.size(); ++q) {
      const double distance = Distance(ego_boxes[p], agent_boxes[q]);
      if (distance <= best) {
        best = distance;
        association[p] = static_cast<int>(q);
      }
    }
  }
  return association;
}

double EdgeConsistency(const Pose2d& p_m, const Pose2d& q_n) {
  // Eq. 4 in closed form: T_pm T_qn⁻¹ = [R(Δθ), t_pm − R(Δθ) t_qn; 0, 1] with Δθ = θ_pm − θ_qn,
  // so ‖T_pm T_qn⁻¹ − I‖_F² = ‖R(Δθ) − I‖_F² + ‖t_pm − R(Δθ) t_qn‖² = 4 (1 − cos Δθ) + ‖·‖².
  const double d = p_m.theta - q_n.theta;
  const double c = std::cos(d), s = std::sin(d);
  const double ex = p_m.x - (c * q_n.x - s * q_n.y);
  const double ey = p_m.y - (s * q_n.x + c * q_n.y);
  return std::exp(-std::sqrt(4.0 * (1.0 - c) + ex * ex + ey * ey));
}

double VectorEdgeConsistency(const Pose2d& p, const Pose2d& m, const Pose2d& q, const Pose2d& n) {
  return std::exp(-std::hypot((m.x - p.x) - (n.x - q.x), (m.y - p.y) - (n.y - q.y)));
}

namespace {

// The star-graph edges T_ab = T_a⁻¹ T_b of every pair of boxes, computed once per matching, with
// the cosine and sine of their angle so that Eq. 4 needs no trigonometry per leaf.
struct Edge {
  double x, y, c, s;
};

// For the vector form an edge is c_b − c_a in the ego frame, with zero angle.
std::vector<Edge> EdgeTable(const std::vector<Pose2d>& boxes, EdgeForm form) {
  const std::size_t n = boxes.size();
  std::vector<Edge> edges(n * n);
  for (std::size_t a = 0; a < n; ++a) {
    for (std::size_t b = 0; b < n; ++b) {
      if (form == EdgeForm::kVector) {
        edges[a * n + b] = {boxes[b].x - boxes[a].x, boxes[b].y - boxes[a].y, 1.0, 0.0};
        continue;
      }
      const Pose2d e = Between(boxes[a], boxes[b]);
      edges[a * n + b] = {e.x, e.y, std::cos(e.theta), std::sin(e.theta)};
    }
  }
  return edges;
}

// EdgeConsistency (Eq. 4) with cos Δθ, sin Δθ from the angle-difference identities, or the
// vector form's distance of the two edge vectors.
double TabledConsistency(const Edge& pm, const Edge& qn, EdgeForm form) {
  if (form == EdgeForm::kVector) return std::exp(-std::hypot(pm.x - qn.x, pm.y - qn.y));
  const double c = pm.c * qn.c + pm.s * qn.s, s = pm.s * qn.c - pm.c * qn.s;
  const double ex = pm.x - (c * qn.x - s * qn.y);
  const double ey = pm.y - (s * qn.x + c * qn.y);
  return std::exp(-std::sqrt(std::max(0.0, 4.0 * (1.0 - c) + ex * ex + ey * ey)));
}

// Eq. 5 over precomputed edges (same definition as EdgeSimilarity below).
double TabledEdgeSimilarity(const std::vector<Edge>& ego_edges, std::size_t ego_count,
                            const std::vector<Edge>& agent_edges, std::size_t agent_count,
                            const std::vector<int>& association, int p, int q, EdgeForm form) {
  double sum = 0.0;
  int leaves = 0;
  for (int m = 0; m < static_cast<int>(ego_count); ++m) {
    const int n = association[m];
    if (m == p || n < 0 || n == q) continue;
    sum += TabledConsistency(ego_edges[p * ego_count + m], agent_edges[q * agent_count + n], form);
    ++leaves;
  }
  return leaves > 0 ? sum / leaves : 0.0;
}

}  // namespace

double EdgeSimilarity(const std::vector<Pose2d>& ego_boxes, const std::vector<Pose2d>& agent_boxes,
                      const std::vector<int>& association, int p, int q, EdgeForm form) {
  double sum = 0.0;
  int leaves = 0;
  for (int m = 0; m < static_cast<int>(ego_boxes.size()); ++m) {
    const int n = association[m];
    if (m == p || n < 0 || n == q) continue;
    if (form == EdgeForm::kVector) {
      sum += VectorEdgeConsistency(ego_boxes[p], ego_boxes[m], agent_boxes[q], agent_boxes[n]);
      ++leaves;
      continue;
    }
    const Pose2d p_m = Between(ego_boxes[p], ego_boxes[m]);      // T_pm = T_p⁻¹ T_m
    const Pose2d q_n = Between(agent_boxes[q], agent_boxes[n]);  // T_qn = T_q⁻¹ T_n
    sum += EdgeConsistency(p_m, q_n);
    ++leaves;
  }
  return leaves > 0 ? sum / leaves : 0.0;  // Eq. 5; no matched leaf: no structural evidence
}

Eigen::MatrixXd SimilarityMatrix(const std::vector<Pose2d>& ego_boxes,
                                 const std::vector<Pose2d>& agent_boxes,
                                 const BoxGraphConfig& config) {
  const std::vector<int> association = InitialAssociation(ego_boxes, agent_boxes, config.tau2);
  const std::vector<Edge> ego_edges = EdgeTable(ego_boxes, config.edge);
  const std::vector<Edge> agent_edges = EdgeTable(agent_boxes, config.edge);
  Eigen::MatrixXd similarity = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(ego_boxes.size()),
                                                     static_cast<Eigen::Index>(agent_boxes.size()));
  for (int p = 0; p < similarity.rows(); ++p) {
    for (int q = 0; q < similarity.cols(); ++q) {
      const double distance = Distance(ego_boxes[p], agent_boxes[q]);
      if (distance > config.tau2) continue;
      if (config.terms == Similarity::kNearest) {
        similarity(p, q) = association[p] == q ? 1.0 : 0.0;  // Eq. 3 alone
        continue;
      }
      const double edge =
          config.terms == Similarity::kDistance
              ? 0.0
              : TabledEdgeSimilarity(ego_edges, ego_boxes.size(), agent_edges, agent_boxes.size(),
                                     association, p, q, config.edge);
      const double near =
          config.terms == Similarity::kEdge ? 0.0 : config.lambda * std::exp(-distance);
      similarity(p, q) = edge + near;  // Eq. 5-7
    }
  }
  return similarity;
}

BoxMatches MatchBoxGraphs(const std::vector<Pose2d>& ego_boxes,
                          const std::vector<Pose2d>& agent_boxes, const BoxGraphConfig& config) {
  const Eigen::MatrixXd similarity = SimilarityMatrix(ego_boxes, agent_boxes, config);
  const std::vector<int> assignment = MaximumWeightAssignment(similarity);
  BoxMatches matches;
  for (int p = 0; p < static_cast<int>(assignment.size()); ++p) {
    const int q = assignment[p];
    if (q < 0 || similarity(p, q) < config.tau1) continue;  // Eq. 2
    matches.pairs.emplace_back(p, q);
    matches.similarities.push_back(similarity(p, q));
  }
  return matches;
}

std::vector<std::vector<int>> CandidateLists(const std::vector<Pose2d>& ego_boxes,
                                             const std::vector<Pose2d>& agent_boxes, double tau2) {
  std::vector<std::vector<int>> candidates(ego_boxes.size());
  for (std::size_t p = 0; p < ego_boxes.size(); ++p) {
    for (std::size_t q = 0; q < agent_boxes.size(); ++q) {
      if (Distance(ego_boxes[p], agent_boxes[q]) <= tau2) {
        candidates[p].push_back(static_cast<int>(q));
      }
    }
    std::sort(candidates[p].begin(), candidates[p].end(), [&](int a, int b) {
      return Distance(ego_boxes[p], agent_boxes[a]) < Distance(ego_boxes[p], agent_boxes[b]);
    });
  }
  return candidates;
}

}  // namespace codiff::pipeline::calib
