#include "pipeline/calib/box_graph.h"

#include <gtest/gtest.h>

#include <cmath>

#include "sim/base/random.h"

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

TEST(VectorEdgeConsistency, ClosedFormAndInvariantToARigidMotionOfBothAgents) {
  const Pose2d p{1.0, 2.0, 0.3}, m{31.0, -7.0, -1.2}, q{1.4, 2.1, 2.0}, n{30.2, -6.5, 0.1};
  // exp(−‖(c_m − c_p) − (c_n − c_q)‖): (30, −9) − (28.8, −8.6) = (1.2, −0.4).
  EXPECT_NEAR(VectorEdgeConsistency(p, m, q, n), std::exp(-std::hypot(1.2, -0.4)), 1e-12);
  // One rigid motion of both agents' boxes (the ego frame itself moved) changes nothing.
  const Pose2d motion{-12.0, 40.0, 2.2};
  EXPECT_NEAR(VectorEdgeConsistency(Compose(motion, p), Compose(motion, m), Compose(motion, q),
                                    Compose(motion, n)),
              VectorEdgeConsistency(p, m, q, n), 1e-12);
  // Box headings do not enter; a translation of the sender's boxes cancels.
  const Pose2d turned_q{q.x, q.y, q.theta + 0.2}, turned_m{m.x, m.y, m.theta - 0.5};
  EXPECT_DOUBLE_EQ(VectorEdgeConsistency(p, turned_m, turned_q, n),
                   VectorEdgeConsistency(p, m, q, n));
  EXPECT_NEAR(
      VectorEdgeConsistency(p, m, {q.x + 0.7, q.y - 0.4, q.theta}, {n.x + 0.7, n.y - 0.4, n.theta}),
      VectorEdgeConsistency(p, m, q, n), 1e-12);
}

TEST(EdgeSimilarity, TheVectorFormDoesNotScaleABoxHeadingErrorByTheEdgeLength) {
  // Two boxes 40 m apart seen by both agents with perfect poses; the sender detects the leaf n
  // 5° off in heading. In Eq. 4, T_m T_n⁻¹ is then a 5° turn about the leaf's centre, which seen
  // from the star centre is off by 2 · 40 m · sin 2.5° = 3.49 m: l = exp(−√(4 (1 − cos 5°) +
  // 3.49²)) = 0.030. The vector form compares centres only: l = 1.
  const std::vector<Pose2d> ego{{0, 0, 0}, {40, 0, 0}};
  const std::vector<Pose2d> agent{{0, 0, 0}, {40, 0, 5 * M_PI / 180}};
  const std::vector<int> association = InitialAssociation(ego, agent, 2.0);
  EXPECT_DOUBLE_EQ(EdgeSimilarity(ego, agent, association, 0, 0, EdgeForm::kVector), 1.0);
  const double chord = 2 * 40 * std::sin(2.5 * M_PI / 180);
  EXPECT_NEAR(EdgeSimilarity(ego, agent, association, 0, 0, EdgeForm::kPose),
              std::exp(-std::sqrt(4 * (1 - std::cos(5 * M_PI / 180)) + chord * chord)), 1e-9);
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
  BoxGraphConfig pose_form;
  pose_form.edge = EdgeForm::kPose;  // Eq. 4 ignores the sender's rotation exactly
  const Eigen::MatrixXd s = SimilarityMatrix(ego, agent, pose_form);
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
  Rng rng(11);
  std::vector<Pose2d> ego, agent;
  for (int k = 0; k < 12; ++k) {
    ego.push_back({30 * rng.Uniform(), 30 * rng.Uniform(), 6 * rng.Uniform() - 3});
    agent.push_back({ego.back().x + 1.5 * rng.Uniform(), ego.back().y + 1.5 * rng.Uniform(),
                     ego.back().theta + 0.2 * rng.Uniform()});
  }
  for (const EdgeForm form : {EdgeForm::kPose, EdgeForm::kVector}) {
    BoxGraphConfig config;
    config.edge = form;
    const Eigen::MatrixXd s = SimilarityMatrix(ego, agent, config);
    const std::vector<int> association = InitialAssociation(ego, agent, config.tau2);
    for (int p = 0; p < 12; ++p) {
      for (int q = 0; q < 12; ++q) {
        const double d = Distance(ego[p], agent[q]);
        const double expected = d > config.tau2
                                    ? 0.0
                                    : EdgeSimilarity(ego, agent, association, p, q, form) +
                                          config.lambda * std::exp(-d);
        EXPECT_NEAR(s(p, q), expected, 1e-12) << p << " " << q;
      }
    }
  }
}

TEST(SimilarityMatrix, EachAblatedTermIsItsShareOfEq7) {
  // The paper's similarity ablation: S_edge alone, λ S_dis alone, or Eq. 3's association alone.
  Rng rng(12);
  std::vector<Pose2d> ego, agent;
  for (int k = 0; k < 10; ++k) {
    ego.push_back({30 * rng.Uniform(), 30 * rng.Uniform(), 6 * rng.Uniform() - 3});
    agent.push_back({ego.back().x + 1.5 * rng.Uniform(), ego.back().y + 1.5 * rng.Uniform(),
                     ego.back().theta + 0.2 * rng.Uniform()});
  }
  BoxGraphConfig config;
  config.lambda = 0.7;
  const Eigen::MatrixXd both = SimilarityMatrix(ego, agent, config);
  config.terms = Similarity::kEdge;
  const Eigen::MatrixXd edge = SimilarityMatrix(ego, agent, config);
  config.terms = Similarity::kDistance;
  const Eigen::MatrixXd distance = SimilarityMatrix(ego, agent, config);
  config.terms = Similarity::kNearest;
  const Eigen::MatrixXd nearest = SimilarityMatrix(ego, agent, config);
  const std::vector<int> association = InitialAssociation(ego, agent, config.tau2);
  for (int p = 0; p < 10; ++p) {
    for (int q = 0; q < 10; ++q) {
      const double d = Distance(ego[p], agent[q]);
      const double near = d > config.tau2 ? 0.0 : 0.7 * std::exp(-d);
      EXPECT_NEAR(distance(p, q), near, 1e-12);
      EXPECT_NEAR(edge(p, q) + distance(p, q), both(p, q), 1e-12);
      EXPECT_EQ(nearest(p, q), association[p] == q ? 1.0 : 0.0) << p << " " << q;
    }
  }
}

TEST(MatchBoxGraphs, WithoutSimilarityTheNearestBoxIsTheMatch) {
  // The sender's pose is 1 m off, and it sees a car the ego does not, 0.5 m from ego box 0: that
  // car is box 0's nearest. Eq. 3 alone takes it; the edge term sees that the pair breaks the
  // graph of the three others (their edges differ by 1.5 m) and keeps the true pair.
  const std::vector<Pose2d> ego{{0, 0, 0}, {0, 20, 0}, {20, 0, 0}, {20, 20, 0}};
  std::vector<Pose2d> agent;
  for (const Pose2d& b : ego) agent.push_back({b.x + 1.0, b.y, b.theta});
  agent.push_back({-0.5, 0, 0});  // index 4: seen by the sender only
  BoxGraphConfig config;
  config.terms = Similarity::kNearest;
  const BoxMatches nearest = MatchBoxGraphs(ego, agent, config);
  ASSERT_EQ(nearest.pairs.size(), 4u);
  EXPECT_EQ(nearest.pairs[0], std::make_pair(0, 4));
  config.terms = Similarity::kBoth;
  const BoxMatches both = MatchBoxGraphs(ego, agent, config);
  ASSERT_EQ(both.pairs.size(), 4u);
  for (const auto& [p, q] : both.pairs) EXPECT_EQ(p, q);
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
  Rng rng(3);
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
