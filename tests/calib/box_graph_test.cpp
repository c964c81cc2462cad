#include "pipeline/calib/box_graph.h"

#include <gtest/gtest.h>

#include <cmath>

#include "sim/random.h"

namespace codiff::pipeline::calib {
namespace {

TEST(EdgeConsistency, ClosedForms) {
  const Pose2d edge{3.0, -2.0, 0.4};
  EXPECT_DOUBLE_EQ(EdgeConsistency(edge, edge), 1.0);
  // T_pm T_qn⁻¹ is a pure translation by d: ‖T − I‖_F = d.
  EXPECT_NEAR(EdgeConsistency({3.5, 0.0, 0.0}, {3.0, 0.0, 0.0}), std::exp(-0.5), 1e-12);
  // A pure rotation by φ: ‖R − I‖_F = √(4 (1 − cos φ)).
  const double phi = 0.3;
  EXPECT_NEAR(EdgeConsistency({0.0, 0.0, phi}, {0.0, 0.0, 0.0}),
              std::exp(-std::sqrt(4.0 * (1.0 - std::cos(phi)))), 1e-12);
}

std::vector<Pose2d> Grid() {
  std::vector<Pose2d> boxes;
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) boxes.push_back({8.0 * i + k, 6.0 * k - i, 0.2 * (i + k)});
  }
  return boxes;
}

TEST(InitialAssociation, NearestWithinTau2) {
  const std::vector<Pose2d> ego{{0, 0, 0}, {10, 0, 0}, {20, 0, 0}};
  const std::vector<Pose2d> agent{{10.5, 0, 0}, {0.3, 0, 0}, {0.9, 0, 0}, {23, 0, 0}};
  EXPECT_EQ(InitialAssociation(ego, agent, 2.0), (std::vector<int>{1, 0, -1}));
}

TEST(SimilarityMatrix, EdgeTermIgnoresARigidMotionOfTheSender) {
  const std::vector<Pose2d> ego = Grid();
  const Pose2d shift{0.4, -0.3, 0.01};  // a small pose error of the sender
  std::vector<Pose2d> agent;
  for (const Pose2d& box : ego) agent.push_back(Compose(shift, box));
  const Eigen::MatrixXd s = SimilarityMatrix(ego, agent, BoxGraphConfig{});
  for (int p = 0; p < s.rows(); ++p) {
    // Every leaf is matched and consistent: S_edge = 1, S = 1 + exp(−dis).
    EXPECT_NEAR(EdgeSimilarity(ego, agent, InitialAssociation(ego, agent, 2.0), p, p), 1.0, 1e-12);
    EXPECT_NEAR(s(p, p), 1.0 + std::exp(-Distance(ego[p], agent[p])), 1e-12);
  }
  // Off-diagonal entries are not candidates (the grid is sparser than τ2).
  EXPECT_EQ((s.array() > 0).count(), s.rows());
}

TEST(SimilarityMatrix, EqualsEq7FromTheDefinitions) {
  // The tabled fast path must give S = S_edge + λ exp(−d) exactly as the definitions compute it.
  sim::Rng rng(11);
  std::vector<Pose2d> ego, agent;
  for (int k = 0; k < 12; ++k) {
    ego.push_back({30 * rng.Uniform(), 30 * rng.Uniform(), 6 * rng.Uniform() - 3});
    agent.push_back({ego.back().x + 1.5 * rng.Uniform(), ego.back().y + 1.5 * rng.Uniform(),
                     ego.back().theta + 0.2 * rng.Uniform()});
  }
  BoxGraphConfig config;
  const Eigen::MatrixXd s = SimilarityMatrix(ego, agent, config);
  const std::vector<int> association = InitialAssociation(ego, agent, config.tau2);
  for (int p = 0; p < 12; ++p) {
    for (int q = 0; q < 12; ++q) {
      const double d = Distance(ego[p], agent[q]);
      const double expected = d > config.tau2 ? 0.0
                                              : EdgeSimilarity(ego, agent, association, p, q) +
                                                    config.lambda * std::exp(-d);
      EXPECT_NEAR(s(p, q), expected, 1e-12) << p << " " << q;
    }
  }
}

TEST(EdgeSimilarity, ZeroWithoutMatchedLeaves) {
  const std::vector<Pose2d> ego{{0, 0, 0}, {30, 0, 0}};
  const std::vector<Pose2d> agent{{0.2, 0, 0}};
  EXPECT_EQ(EdgeSimilarity(ego, agent, InitialAssociation(ego, agent, 2.0), 0, 0), 0.0);
  const BoxMatches matches = MatchBoxGraphs(ego, agent, BoxGraphConfig{});
  ASSERT_EQ(matches.pairs.size(), 1u);  // S = exp(−0.2) = 0.82 ≥ τ1 on distance alone
  EXPECT_NEAR(matches.similarities[0], std::exp(-0.2), 1e-12);
}

TEST(MatchBoxGraphs, RecoversAShuffledCorrespondence) {
  const std::vector<Pose2d> ego = Grid();
  sim::Rng rng(3);
  std::vector<int> order{4, 1, 7, 0, 8, 2, 6, 3, 5};
  const Pose2d error{0.8, 0.5, 0.01};
  std::vector<Pose2d> agent;
  for (const int p : order) {
    Pose2d box = Compose(error, ego[p]);
    box.x += 0.05 * rng.Gaussian();
    box.y += 0.05 * rng.Gaussian();
    agent.push_back(box);
  }
  agent.push_back({100, 100, 0});  // seen by the sender only
  const BoxMatches matches = MatchBoxGraphs(ego, agent, BoxGraphConfig{});
  ASSERT_EQ(matches.pairs.size(), ego.size());
  for (const auto& [p, q] : matches.pairs) EXPECT_EQ(order[q], p);
  for (const double s : matches.similarities) EXPECT_GE(s, 0.5);
}

TEST(CandidateLists, NearestFirst) {
  const std::vector<Pose2d> ego{{0, 0, 0}};
  const std::vector<Pose2d> agent{{1.5, 0, 0}, {0.5, 0, 0}, {5, 0, 0}};
  EXPECT_EQ(CandidateLists(ego, agent, 2.0)[0], (std::vector<int>{1, 0}));
}

}  // namespace
}  // namespace codiff::pipeline::calib
