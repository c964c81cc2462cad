#include "pipeline/calib/hungarian.h"

#include <limits>

#include "sim/base/error.h"

namespace codiff::pipeline::calib {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// The shortest-augmenting-path form of the Hungarian method with dual potentials, on a cost
// matrix of rows ≤ cols. Indices are 1-based; column 0 is a virtual column that holds the row
// being inserted. Invariant: cost(r, c) - row_potential[r] - col_potential[c] ≥ 0, with equality
// on matched pairs, so the final matching is optimal (complementary slackness).
class MinCostAssignment {
 public:
  explicit MinCostAssignment(const Eigen::MatrixXd& cost)
      : cost_(cost),
        rows_(static_cast<int>(cost.rows())),
        cols_(static_cast<int>(cost.cols())),
        row_potential_(rows_ + 1, 0.0),
        col_potential_(cols_ + 1, 0.0),
        row_of_col_(cols_ + 1, 0),
        previous_col_(cols_ + 1, 0) {}

  std::vector<int> Solve() {
    for (int row = 1; row <= rows_; ++row) InsertRow(row);
    std::vector<int> assignment(rows_, -1);
    for (int col = 1; col <= cols_; ++col) {
      if (row_of_col_[col] != 0) assignment[row_of_col_[col] - 1] = col - 1;
    }
    return assignment;
  }

 private:
  // Dijkstra-like growth of alternating trees from `row` on reduced costs until a free column is
  // reached, then flips the path.
  void InsertRow(int row) {
    row_of_col_[0] = row;
    std::vector<double> slack(cols_ + 1, kInfinity);
    std::vector<bool> in_tree(cols_ + 1, false);
    int col = 0;
    do {
      in_tree[col] = true;
      const int tree_row = row_of_col_[col];
      double delta = kInfinity;
      int next_col = 0;
      for (int c = 1; c <= cols_; ++c) {
        if (in_tree[c]) continue;
        const double reduced =
            cost_(tree_row - 1, c - 1) - row_potential_[tree_row] - col_potential_[c];
        if (reduced < slack[c]) {
          slack[c] = reduced;
          previous_col_[c] = col;
        }
        if (slack[c] < delta) {
          delta = slack[c];
          next_col = c;
        }
      }
      for (int c = 0; c <= cols_; ++c) {
        if (in_tree[c]) {
          row_potential_[row_of_col_[c]] += delta;
          col_potential_[c] -= delta;
        } else {
          slack[c] -= delta;
        }
      }
      col = next_col;
    } while (row_of_col_[col] != 0);
    // Augment along the stored path back to the virtual column.
    while (col != 0) {
      const int previous = previous_col_[col];
      row_of_col_[col] = row_of_col_[previous];
      col = previous;
    }
  }

  const Eigen::MatrixXd& cost_;
  int rows_, cols_;
  std::vector<double> row_potential_, col_potential_;
  std::vector<int> row_of_col_, previous_col_;
};

}  // namespace

std::vector<int> MaximumWeightAssignment(const Eigen::MatrixXd& similarity) {
  if (!similarity.allFinite()) {
    throw MakeError("MaximumWeightAssignment: the similarity matrix has a non-finite entry");
  }
  if (similarity.size() == 0) return std::vector<int>(similarity.rows(), -1);
  if (similarity.rows() <= similarity.cols()) {
    const Eigen::MatrixXd cost = -similarity;
    return MinCostAssignment(cost).Solve();
  }
  // More rows than columns: assign columns to rows and invert.
  const Eigen::MatrixXd cost = -similarity.transpose();
  const std::vector<int> row_of_col = MinCostAssignment(cost).Solve();
  std::vector<int> assignment(similarity.rows(), -1);
  for (int col = 0; col < static_cast<int>(row_of_col.size()); ++col) {
    assignment[row_of_col[col]] = col;
  }
  return assignment;
}

double AssignmentWeight(const Eigen::MatrixXd& similarity, const std::vector<int>& assignment) {
  double total = 0.0;
  for (int row = 0; row < static_cast<int>(assignment.size()); ++row) {
    if (assignment[row] >= 0) total += similarity(row, assignment[row]);
  }
  return total;
}

namespace {

// Depth-first search for an augmenting path from `row`; flips it on success.
bool Augment(int row, const std::vector<std::vector<int>>& adjacency, std::vector<bool>* visited,
             std::vector<int>* row_of_col, std::vector<int>* col_of_row) {
  for (const int col : adjacency[row]) {
    if ((*visited)[col]) continue;
    (*visited)[col] = true;
    const int owner = (*row_of_col)[col];
    if (owner < 0 || Augment(owner, adjacency, visited, row_of_col, col_of_row)) {
      (*row_of_col)[col] = row;
      (*col_of_row)[row] = col;
      return true;
    }
  }
  return false;
}

}  // namespace

std::vector<int> MaximumCardinalityMatching(const std::vector<std::vector<int>>& adjacency,
                                            int cols) {
  for (const auto& row : adjacency) {
    for (const int col : row) {
      if (col < 0 || col >= cols) {
        throw MakeError("MaximumCardinalityMatching: column ", col, " outside [0, ", cols, ")");
      }
    }
  }
  std::vector<int> row_of_col(cols, -1);
  std::vector<int> col_of_row(adjacency.size(), -1);
  for (int row = 0; row < static_cast<int>(adjacency.size()); ++row) {
    std::vector<bool> visited(cols, false);
    Augment(row, adjacency, &visited, &row_of_col, &col_of_row);
  }
  return col_of_row;
}

}  // namespace codiff::pipeline::calib
