#pragma once
// Star-graph box matching of the PCM (paper §3.2, Eq. 2–7). Both box sets are BEV poses in the
// ego's frame: the ego's own boxes, and agent j's boxes moved into the ego's frame with j's
// received (noisy) pose. Metres and radians throughout.
//
//   initial association (Eq. 3)   A(p) = argmin_q dis(p, q) over dis(p, q) ≤ τ2
//   edge of a star graph          T_pm = T_p⁻¹ T_m  (3×3 SE(2) matrices of the box poses)
//   edge consistency (Eq. 4)      l(e_pm, e_qn) = exp(−‖T_pm T_qn⁻¹ − I‖_F) (EdgeForm::kPose)
//   heading-robust variant        l(e_pm, e_qn) = exp(−‖(c_m − c_p) − (c_n − c_q)‖) (kVector)
//   edge similarity (Eq. 5)       S_edge(p, q) = mean of l over leaves m of p with n = A(m)
//   distance similarity (Eq. 6)   S_dis(p, q) = exp(−dis(p, q))
//   total (Eq. 7)                 S = S_edge + λ S_dis,   kept if S ≥ τ1 after Kuhn–Munkres
//
// The paper's similarity ablation drops terms (Similarity): S = S_edge alone, λ S_dis alone, or
// neither, where the initial association itself is the match (S = 1 for A(p), 0 otherwise).
//
// T_pm is invariant to a rigid motion applied to all boxes of one set, so S_edge does not see the
// pose error of the sender; S_dis does, and τ2 bounds how large an error can be recovered. But
// T_pm is expressed in box p's own frame: a heading error ε of the detected box p turns the whole
// edge by ε, an error of ε·|c_m − c_p| (5° at 40 m: 3.5 m), so on detector boxes Eq. 4 refutes
// true pairs. The vector form compares the centre-to-centre edges in the ego frame instead (the
// sender's boxes already mapped through its received pose): box headings do not enter, a
// translation error of the sender cancels, and its rotation error δ costs δ·|edge| (0.4° at
// 40 m: 0.28 m). It is invariant to one rigid motion applied to both agents.

#include <cstdint>
#include <utility>
#include <vector>

#include "pipeline/calib/se2.h"

namespace codiff::pipeline::calib {

enum class EdgeForm : std::uint8_t {
  kPose,    ///< Eq. 4 as written: relative SE(2) poses in each star centre's frame
  kVector,  ///< centre-to-centre vectors in the ego frame (heading-robust)
};

/// Which terms S holds: both (Eq. 7), S_edge only, S_dis only, or none (Eq. 3's nearest box).
enum class Similarity : std::uint8_t { kBoth, kEdge, kDistance, kNearest };

struct BoxGraphConfig {
  double tau1 = 0.5;    ///< minimum total similarity S of an accepted pair
  double lambda = 1.0;  ///< weight of S_dis in S
  double tau2 = 2.0;    ///< m: centre distance of a candidate pair
  EdgeForm edge = EdgeForm::kVector;
  Similarity terms = Similarity::kBoth;
};

/// Eq. 3: for each ego box p, the agent box nearest to it within τ2, or -1.
std::vector<int> InitialAssociation(const std::vector<Pose2d>& ego_boxes,
                                    const std::vector<Pose2d>& agent_boxes, double tau2);

/// Eq. 4 for one pair of edges given as relative poses (T_pm, T_qn).
double EdgeConsistency(const Pose2d& p_m, const Pose2d& q_n);

/// The vector form for the edges p→m (ego boxes) and q→n (agent boxes), all in the ego frame:
/// exp(−‖(c_m − c_p) − (c_n − c_q)‖) over the box centres.
double VectorEdgeConsistency(const Pose2d& p, const Pose2d& m, const Pose2d& q, const Pose2d& n);

/// Eq. 5: S_edge of the pair (p, q) given the initial association. Leaves are the other ego boxes
/// m ≠ p whose A(m) exists and differs from q. S_edge = 0 when no leaf is matched: a lone box
/// carries no structural evidence, so only S_dis can make it pass τ1.
double EdgeSimilarity(const std::vector<Pose2d>& ego_boxes, const std::vector<Pose2d>& agent_boxes,
                      const std::vector<int>& association, int p, int q,
                      EdgeForm form = EdgeForm::kPose);

/// Eq. 7 for every pair: S(p, q) for candidates (dis ≤ τ2), 0 elsewhere (0 < τ1 is never kept).
/// Rows are ego boxes, columns agent boxes.
Eigen::MatrixXd SimilarityMatrix(const std::vector<Pose2d>& ego_boxes,
                                 const std::vector<Pose2d>& agent_boxes,
                                 const BoxGraphConfig& config);

struct BoxMatches {
  std::vector<std::pair<int, int>> pairs;  ///< (ego box index, agent box index), by ego index
  std::vector<double> similarities;        ///< S of each pair
};

/// Eq. 2: Kuhn–Munkres on S, pairs with S ≥ τ1.
BoxMatches MatchBoxGraphs(const std::vector<Pose2d>& ego_boxes,
                          const std::vector<Pose2d>& agent_boxes, const BoxGraphConfig& config);

/// Candidate lists for a weight-blind matching: for each ego box, the agent boxes within τ2,
/// nearest first.
std::vector<std::vector<int>> CandidateLists(const std::vector<Pose2d>& ego_boxes,
                                             const std::vector<Pose2d>& agent_boxes, double tau2);

}  // namespace codiff::pipeline::calib
