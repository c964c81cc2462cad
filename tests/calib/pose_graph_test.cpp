#include "pipeline/calib/pose_graph.h"

#include <gtest/gtest.h>

#include <memory>

#include "pipeline/calib/pose_graph_residuals.h"
#include "sim/base/error.h"
#include "sim/base/random.h"

namespace codiff::pipeline::calib {
namespace {

// Exactness checks converge to machine precision, not to the defaults' (sub-micrometre) stop.
PoseGraphOptions TightOptions() {
  PoseGraphOptions options;
  options.function_tolerance = 1e-14;
  options.gradient_tolerance = 1e-16;
  options.parameter_tolerance = 1e-14;
  return options;
}

Pose2d RandomPose(Rng* rng) {
  return {20.0 * rng->Uniform() - 10.0, 20.0 * rng->Uniform() - 10.0,
          (2.0 * rng->Uniform() - 1.0) * M_PI};
}

TEST(RelativePose2dError, ValueIsTheWhitenedRelativePoseError) {
  const Pose2d e_a{1.0, 2.0, M_PI / 2};
  const Pose2d e_b{1.0, 5.0, M_PI / 2 + 0.1};  // 3 m straight ahead of A, turned by 0.1
  const RelativePose2dError error({2.5, 0.5, 0.3}, {2.0, 4.0, 10.0});
  const double a[3] = {e_a.x, e_a.y, e_a.theta}, b[3] = {e_b.x, e_b.y, e_b.theta};
  double r[3];
  error(a, b, r);
  EXPECT_NEAR(r[0], 2.0 * (3.0 - 2.5), 1e-12);
  EXPECT_NEAR(r[1], 4.0 * (0.0 - 0.5), 1e-12);
  EXPECT_NEAR(r[2], 10.0 * (0.1 - 0.3), 1e-12);
  // The angle wraps: θ_B − θ_A − θ_Z = 2π − 0.1 counts as −0.1.
  const RelativePose2dError wrapped({3.0, 0.0, -2.0 * M_PI + 0.2}, {1.0, 1.0, 1.0});
  wrapped(a, b, r);
  EXPECT_NEAR(r[2], -0.1, 1e-12);
}

TEST(RelativePose2dError, JacobiansMatchCentralDifferences) {
  Rng rng(11);
  for (int trial = 0; trial < 200; ++trial) {
    const Pose2d measurement = RandomPose(&rng);
    const Eigen::Vector3d sqrt_information(1.0 + rng.Uniform(), 0.5 + rng.Uniform(),
                                           10.0 * rng.Uniform());
    std::unique_ptr<ceres::CostFunction> cost(
        RelativePose2dError::Create(measurement, sqrt_information));
    const RelativePose2dError functor(measurement, sqrt_information);
    const Pose2d pa = RandomPose(&rng), pb = RandomPose(&rng);
    double blocks[2][3] = {{pa.x, pa.y, pa.theta}, {pb.x, pb.y, pb.theta}};
    const double* parameters[2] = {blocks[0], blocks[1]};
    double residual[3], jacobian_a[9], jacobian_b[9];
    double* jacobians[2] = {jacobian_a, jacobian_b};
    ASSERT_TRUE(cost->Evaluate(parameters, residual, jacobians));
    const double h = 1e-6;
    for (int block = 0; block < 2; ++block) {
      for (int k = 0; k < 3; ++k) {
        double plus[3], minus[3];
        blocks[block][k] += h;
        functor(blocks[0], blocks[1], plus);
        blocks[block][k] -= 2.0 * h;
        functor(blocks[0], blocks[1], minus);
        blocks[block][k] += h;
        for (int row = 0; row < 3; ++row) {
          // The wrapped angle jumps by 2π·σ⁻¹ at ±π; skip a difference that straddles it.
          if (std::abs(plus[row] - minus[row]) > 1.0) continue;
          const double numeric = (plus[row] - minus[row]) / (2.0 * h);
          EXPECT_NEAR(jacobians[block][row * 3 + k], numeric, 1e-6 * (1.0 + std::abs(numeric)))
              << "trial " << trial << " block " << block << " row " << row << " col " << k;
        }
      }
    }
  }
}

// Ego + one agent + five objects, measurements exact: the optimum is the truth.
TEST(SolvePoseGraph, RecoversExactPosesAndKeepsTheEgoFixed) {
  Rng rng(5);
  const Pose2d ego{0.0, 0.0, 0.0}, agent{12.0, -4.0, 0.7};
  PoseGraph graph;
  graph.agents = {ego, {agent.x + 0.6, agent.y - 0.4, agent.theta + 0.02}};
  for (int k = 0; k < 5; ++k) {
    const Pose2d object = RandomPose(&rng);
    graph.objects.push_back({object.x + 0.3, object.y, object.theta});
    graph.observations.push_back({0, k, Between(ego, object), {5.0, 5.0, 10.0}});
    graph.observations.push_back({1, k, Between(agent, object), {5.0, 5.0, 10.0}});
  }
  const PoseGraphSummary summary = SolvePoseGraph(graph, TightOptions());
  ASSERT_TRUE(summary.usable) << summary.report;
  EXPECT_EQ(summary.agents[0].x, 0.0);
  EXPECT_EQ(summary.agents[0].theta, 0.0);
  EXPECT_NEAR(summary.agents[1].x, agent.x, 1e-9);
  EXPECT_NEAR(summary.agents[1].y, agent.y, 1e-9);
  EXPECT_NEAR(summary.agents[1].theta, agent.theta, 1e-9);
  EXPECT_LT(summary.final_cost, 1e-16);
  EXPECT_GT(summary.iterations, 0);
}

TEST(SolvePoseGraph, PriorAloneKeepsTheAgentAtItsReceivedPose) {
  PoseGraph graph;
  graph.agents = {{0, 0, 0}, {3, 4, 0.5}};
  graph.priors.push_back({1, {2, 5, 0.4}, {2.0, 2.0, 100.0}});
  const PoseGraphSummary summary = SolvePoseGraph(graph, TightOptions());
  ASSERT_TRUE(summary.usable);
  EXPECT_NEAR(summary.agents[1].x, 2.0, 1e-9);
  EXPECT_NEAR(summary.agents[1].y, 5.0, 1e-9);
  EXPECT_NEAR(summary.agents[1].theta, 0.4, 1e-9);
}

TEST(SolvePoseGraph, RejectsBadGraphsAndLosses) {
  PoseGraph graph;
  EXPECT_THROW(SolvePoseGraph(graph, PoseGraphOptions{}), Error);
  graph.agents = {{0, 0, 0}};
  graph.observations.push_back({0, 3, {}, {1, 1, 1}});
  EXPECT_THROW(SolvePoseGraph(graph, PoseGraphOptions{}), Error);
}

}  // namespace
}  // namespace codiff::pipeline::calib
