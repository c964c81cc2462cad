#include "pipeline/calib/hungarian.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <set>

#include "sim/base/error.h"
#include "sim/base/random.h"

namespace codiff::pipeline::calib {
namespace {

// The best total over all injective maps of the smaller side into the larger, by enumerating
// every permutation of the larger side's indices.
double BruteForceBest(const Eigen::MatrixXd& similarity) {
  const bool transpose = similarity.rows() > similarity.cols();
  const Eigen::MatrixXd m = transpose ? Eigen::MatrixXd(similarity.transpose()) : similarity;
  std::vector<int> cols(m.cols());
  std::iota(cols.begin(), cols.end(), 0);
  double best = -INFINITY;
  do {
    double total = 0.0;
    for (int r = 0; r < m.rows(); ++r) total += m(r, cols[r]);
    best = std::max(best, total);
  } while (std::next_permutation(cols.begin(), cols.end()));
  return best;
}

TEST(MaximumWeightAssignment, MatchesBruteForceOnRandomRectangularMatrices) {
  Rng rng(20240601);
  for (int rows = 1; rows <= 5; ++rows) {
    for (int cols = 1; cols <= 5; ++cols) {
      for (int trial = 0; trial < 40; ++trial) {
        Eigen::MatrixXd similarity(rows, cols);
        for (int i = 0; i < similarity.size(); ++i) {
          // Some integer-valued matrices to provoke ties, the rest continuous and signed.
          similarity(i) =
              trial % 4 == 0 ? std::floor(rng.Uniform() * 3.0) : 4.0 * rng.Uniform() - 1.0;
        }
        const std::vector<int> assignment = MaximumWeightAssignment(similarity);
        ASSERT_EQ(static_cast<int>(assignment.size()), rows);
        std::set<int> used;
        for (const int col : assignment) {
          if (col < 0) continue;
          ASSERT_LT(col, cols);
          EXPECT_TRUE(used.insert(col).second) << "column used twice";
        }
        EXPECT_EQ(static_cast<int>(used.size()), std::min(rows, cols));
        EXPECT_NEAR(AssignmentWeight(similarity, assignment), BruteForceBest(similarity), 1e-9)
            << rows << "x" << cols << " trial " << trial << "\n"
            << similarity;
      }
    }
  }
}

TEST(MaximumWeightAssignment, HandExample) {
  Eigen::MatrixXd similarity(3, 3);
  similarity << 1, 9, 1,  //
      8, 9, 1,            //
      1, 1, 2;
  // Greedy would take (0,1) or (1,1) = 9; the optimum is (0,1) + (1,0) + (2,2) = 19.
  EXPECT_EQ(MaximumWeightAssignment(similarity), (std::vector<int>{1, 0, 2}));
  EXPECT_EQ(MaximumWeightAssignment(Eigen::MatrixXd(0, 4)).size(), 0u);
  EXPECT_EQ(MaximumWeightAssignment(Eigen::MatrixXd(2, 0)), (std::vector<int>{-1, -1}));
}

TEST(MaximumWeightAssignment, RejectsNonFiniteEntries) {
  Eigen::MatrixXd similarity = Eigen::MatrixXd::Ones(2, 2);
  similarity(1, 0) = NAN;
  EXPECT_THROW(MaximumWeightAssignment(similarity), Error);
}

int BruteForceCardinality(const std::vector<std::vector<int>>& adjacency, int row,
                          std::vector<bool>* used) {
  if (row == static_cast<int>(adjacency.size())) return 0;
  int best = BruteForceCardinality(adjacency, row + 1, used);  // leave this row out
  for (const int col : adjacency[row]) {
    if ((*used)[col]) continue;
    (*used)[col] = true;
    best = std::max(best, 1 + BruteForceCardinality(adjacency, row + 1, used));
    (*used)[col] = false;
  }
  return best;
}

TEST(MaximumCardinalityMatching, MatchesBruteForceOnRandomGraphs) {
  Rng rng(7);
  for (int trial = 0; trial < 300; ++trial) {
    const int rows = 1 + static_cast<int>(rng.Below(6));
    const int cols = 1 + static_cast<int>(rng.Below(6));
    std::vector<std::vector<int>> adjacency(rows);
    for (auto& row : adjacency) {
      for (int col = 0; col < cols; ++col) {
        if (rng.Uniform() < 0.35) row.push_back(col);
      }
    }
    const std::vector<int> match = MaximumCardinalityMatching(adjacency, cols);
    std::set<int> used;
    for (int r = 0; r < rows; ++r) {
      if (match[r] < 0) continue;
      EXPECT_NE(std::find(adjacency[r].begin(), adjacency[r].end(), match[r]), adjacency[r].end());
      EXPECT_TRUE(used.insert(match[r]).second);
    }
    std::vector<bool> taken(cols, false);
    EXPECT_EQ(static_cast<int>(used.size()), BruteForceCardinality(adjacency, 0, &taken));
  }
}

TEST(MaximumCardinalityMatching, IgnoresWeightsAndChecksColumns) {
  // Row 0 may take 0 or 1, row 1 only 0: a maximum matching must give row 0 column 1.
  EXPECT_EQ(MaximumCardinalityMatching({{0, 1}, {0}}, 2), (std::vector<int>{1, 0}));
  EXPECT_THROW(MaximumCardinalityMatching({{2}}, 2), Error);
}

}  // namespace
}  // namespace codiff::pipeline::calib
