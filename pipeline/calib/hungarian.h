#pragma once
// Bipartite assignment for the box matching of the PCM (paper §3.2, "Graph Matching"): the
// Kuhn–Munkres (Hungarian) algorithm on a similarity matrix, and the weight-blind
// maximum-cardinality matching that the RoCo-style aligner uses instead.

#include <Eigen/Core>
#include <vector>

namespace codiff::pipeline::calib {

/// Kuhn–Munkres, O(n² m) for an n × m matrix (n ≤ m after an internal transpose): the
/// assignment of rows to distinct columns that maximises the total similarity. Every row of a
/// matrix with rows ≤ cols is assigned; with rows > cols, rows - cols rows stay unassigned.
/// Filtering weak pairs (similarity below a threshold) is the caller's job.
/// @return assignment[r] = the column of row r, or -1 if row r is unassigned.
/// @throws codiff::Error if an entry is not finite.
std::vector<int> MaximumWeightAssignment(const Eigen::MatrixXd& similarity);

/// Total similarity of an assignment as returned above (unassigned rows add nothing).
double AssignmentWeight(const Eigen::MatrixXd& similarity, const std::vector<int>& assignment);

/// A maximum-cardinality matching of a bipartite graph that ignores weights (augmenting paths,
/// Kuhn's algorithm, O(V E)); `adjacency[r]` lists the columns (in [0, cols)) row r may take.
/// Among maximum matchings, which one is returned depends only on the adjacency order.
/// @return match[r] = the column of row r, or -1.
/// @throws codiff::Error if a listed column is outside [0, cols).
std::vector<int> MaximumCardinalityMatching(const std::vector<std::vector<int>>& adjacency,
                                            int cols);

}  // namespace codiff::pipeline::calib
