// Accuracy of the aligners under the paper's noise protocol (σ = 0.4 m / 0.4° on the received
// poses) with realistic detector noise, and the cost of one Calibrate() call.

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <map>

#include "pipeline/calib/aligner.h"
#include "sim/base/random.h"
#include "synthetic_scene.h"

namespace codiff::pipeline::calib {
namespace {

double Median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const std::size_t n = values.size();
  return n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

struct Errors {
  std::vector<double> metres, degrees;
  std::map<Fallback, int> fallbacks;
};

// The paper's protocol: σ 0.4 m / 0.4° on the received poses, 20 boxes with 0.1 m / 1° noise.
testing::SceneOptions PaperNoise() {
  testing::SceneOptions options;
  options.objects = 20;
  options.agents = 3;
  options.half_extent = 40.0;
  options.agent_spread = 20.0;
  options.box_noise_m = 0.1;
  options.box_noise_deg = 1.0;
  options.pose_noise_m = 0.4;
  options.pose_noise_deg = 0.4;
  return options;
}

// Each sender misses ~20% of the objects and adds ~3 false positives of its own.
void DropAndAddBoxes(std::uint64_t seed, testing::SyntheticScene* scene) {
  Rng rng(seed);
  for (auto& message : scene->messages) {
    std::vector<BoxMeasurement> kept;
    for (const BoxMeasurement& box : message.boxes) {
      if (rng.Uniform() >= 0.2) kept.push_back(box);
    }
    for (int k = 0; k < 3; ++k) {
      BoxMeasurement ghost = kept.empty() ? BoxMeasurement{} : kept[0];
      const Pose2d l_ghost = testing::RandomPose(&rng, 30.0);
      ghost.box.center = {l_ghost.x, l_ghost.y, -1.0};
      ghost.box.yaw = l_ghost.theta;
      ghost.truth_uid = -1;
      kept.push_back(ghost);
    }
    message.boxes = kept;
  }
}

Errors Trials(const std::string& name, int trials, const testing::SceneOptions& scene_options,
              bool clutter = false) {
  const std::unique_ptr<Aligner> aligner = MakeAligner(name, CalibrationConfig{});
  Errors errors;
  for (int trial = 0; trial < trials; ++trial) {
    testing::SceneOptions options = scene_options;
    options.seed = 1000 + static_cast<std::uint64_t>(trial);
    testing::SyntheticScene scene = testing::MakeScene(options);
    if (clutter) DropAndAddBoxes(options.seed + 7, &scene);
    const CalibrationResult result = aligner->Calibrate(scene.messages);
    for (int j = 1; j < options.agents; ++j) {
      const testing::PoseError error = testing::RelativeError(scene, result, j);
      errors.metres.push_back(error.metres);
      errors.degrees.push_back(error.degrees);
      ++errors.fallbacks[result.agents[j].fallback];
    }
  }
  return errors;
}

// Prints one line per aligner; returns (median m, median deg) by name.
std::map<std::string, std::pair<double, double>> Report(const char* title, int trials,
                                                        const testing::SceneOptions& options,
                                                        bool clutter) {
  std::printf("%s (%d trials x %d senders)\n", title, trials, options.agents - 1);
  std::map<std::string, std::pair<double, double>> medians;
  for (const char* name : {"none", "pcm", "roco", "coalign"}) {
    const Errors errors = Trials(name, trials, options, clutter);
    medians[name] = {Median(errors.metres), Median(errors.degrees)};
    std::printf("%-8s median %.4f m %.4f deg  (p90 %.4f m)  fallbacks:", name, medians[name].first,
                medians[name].second, [&] {
                  std::vector<double> m = errors.metres;
                  std::sort(m.begin(), m.end());
                  return m[m.size() * 9 / 10];
                }());
    for (const auto& [fallback, count] : errors.fallbacks) {
      std::printf(" %s=%d", FallbackName(fallback), count);
    }
    std::printf("\n");
  }
  return medians;
}

TEST(CalibrationStatistics, MedianErrorAtPaperNoiseLevel) {
  auto medians = Report("sigma 0.4 m / 0.4 deg, 20 boxes", 150, PaperNoise(), false);
  EXPECT_LE(medians["pcm"].first, 0.10);
  EXPECT_LE(medians["pcm"].second, 0.15);
  EXPECT_LT(medians["pcm"].first, medians["none"].first);
}

// Harder, report-only: a dense scene (60 objects in 50 m x 50 m), misses and false positives,
// and twice the paper's noise.
TEST(CalibrationStatistics, DenseClutteredSceneAtDoubleNoise) {
  testing::SceneOptions options = PaperNoise();
  options.objects = 60;
  options.half_extent = 25.0;
  options.agent_spread = 15.0;
  options.pose_noise_m = 0.8;
  options.pose_noise_deg = 0.8;
  auto medians = Report("dense, cluttered, sigma 0.8 m / 0.8 deg", 100, options, true);
  EXPECT_LT(medians["pcm"].first, medians["none"].first);
}

TEST(CalibrationStatistics, TimePerCallFiveAgentsSixtyBoxes) {
  testing::SceneOptions options;
  options.objects = 60;
  options.agents = 5;
  options.half_extent = 60.0;
  options.agent_spread = 25.0;
  options.box_noise_m = 0.1;
  options.box_noise_deg = 1.0;
  options.pose_noise_m = 0.4;
  options.pose_noise_deg = 0.4;
  for (const char* name : {"pcm", "roco", "coalign"}) {
    const std::unique_ptr<Aligner> aligner = MakeAligner(name, CalibrationConfig{});
    std::vector<double> milliseconds;
    int calibrated = 0;
    for (int trial = 0; trial < 20; ++trial) {
      options.seed = 500 + static_cast<std::uint64_t>(trial);
      const testing::SyntheticScene scene = testing::MakeScene(options);
      const CalibrationResult result = aligner->Calibrate(scene.messages);
      milliseconds.push_back(result.milliseconds);
      calibrated += 4 - result.CountFallbacks(Fallback::kTooFewMatches) -
                    result.CountFallbacks(Fallback::kDegenerateGeometry) -
                    result.CountFallbacks(Fallback::kImplausibleCorrection) -
                    result.CountFallbacks(Fallback::kSolverFailure);
    }
    std::printf("%-8s 5 agents x 60 boxes: median %.2f ms per Calibrate (%d/80 calibrated)\n", name,
                Median(milliseconds), calibrated);
    EXPECT_LT(Median(milliseconds), 1000.0);
  }
}

}  // namespace
}  // namespace codiff::pipeline::calib
