#pragma once
// Synthetic cooperative scenes for the calibration tests: objects on the plane, agents that see
// them (with optional detector noise) and send noisy poses. Deterministic for a seed.

#include <cmath>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/calib/se2.h"
#include "sim/base/random.h"

namespace codiff::pipeline::calib {

/// gtest prints fallbacks by name.
inline void PrintTo(Fallback fallback, std::ostream* out) { *out << FallbackName(fallback); }

/// The tests name aligners as a user does: "pcm" (the edge's parse, then the library's factory).
inline std::unique_ptr<Aligner> MakeAligner(const std::string& name,
                                            const CalibrationConfig& config) {
  return MakeAligner(config::ParseEnum<AlignerKind>(name, "aligner"), config);
}

}  // namespace codiff::pipeline::calib

namespace codiff::pipeline::calib::testing {

struct SceneOptions {
  int objects = 20;
  int agents = 3;               ///< ego included
  double half_extent = 40.0;    ///< m: objects lie in [-h, h]²
  double min_separation = 3.5;  ///< m between object centres
  double agent_spread = 20.0;   ///< m: senders lie in [-s, s]² around the origin
  double range = 1e9;           ///< m: an agent sees objects within this distance
  double box_noise_m = 0.0;     ///< σ of detected centre x, y
  double box_noise_deg = 0.0;   ///< σ of detected yaw
  double pose_noise_m = 0.0;    ///< σ of received x, y (senders only; the ego's is exact)
  double pose_noise_deg = 0.0;  ///< σ of received yaw
  std::uint64_t seed = 1;
};

struct SyntheticScene {
  std::vector<Pose2d> objects_w;  ///< true object poses in W
  std::vector<Pose2d> lidars_w;   ///< true LiDAR poses X_W_L; [0] = ego
  std::vector<AgentMessage> messages;
};

inline Pose2d RandomPose(Rng* rng, double half_extent) {
  return {(2.0 * rng->Uniform() - 1.0) * half_extent, (2.0 * rng->Uniform() - 1.0) * half_extent,
          (2.0 * rng->Uniform() - 1.0) * M_PI};
}

inline std::vector<Pose2d> RandomObjects(Rng* rng, const SceneOptions& options) {
  std::vector<Pose2d> objects;
  while (static_cast<int>(objects.size()) < options.objects) {
    const Pose2d candidate = RandomPose(rng, options.half_extent);
    bool free = true;
    for (const Pose2d& other : objects)
      free = free && Distance(other, candidate) >= options.min_separation;
    if (free) objects.push_back(candidate);
  }
  return objects;
}

/// What an agent at X_W_L detects of `objects_w`, in its frame, with noise and matching variances.
inline std::vector<BoxMeasurement> Detect(const Pose2d& w_l, const std::vector<Pose2d>& objects_w,
                                          const SceneOptions& options, Rng* rng) {
  const double sigma_yaw = options.box_noise_deg * M_PI / 180.0;
  std::vector<BoxMeasurement> boxes;
  for (std::size_t k = 0; k < objects_w.size(); ++k) {
    if (Distance(w_l, objects_w[k]) > options.range) continue;
    const Pose2d l_o = Between(w_l, objects_w[k]);
    BoxMeasurement box;
    box.box.center = {l_o.x + options.box_noise_m * rng->Gaussian(),
                      l_o.y + options.box_noise_m * rng->Gaussian(), -1.0};
    box.box.yaw = WrapAngle(l_o.theta + sigma_yaw * rng->Gaussian());
    box.box.size = {4.5, 1.9, 1.6};
    if (options.box_noise_m > 0.0) {
      box.variance = {options.box_noise_m * options.box_noise_m,
                      options.box_noise_m * options.box_noise_m, sigma_yaw * sigma_yaw};
    }
    box.truth_uid = static_cast<int>(k);
    boxes.push_back(box);
  }
  return boxes;
}

inline SyntheticScene MakeScene(const SceneOptions& options) {
  Rng rng(options.seed);
  SyntheticScene scene;
  scene.objects_w = RandomObjects(&rng, options);
  for (int j = 0; j < options.agents; ++j) {
    const Pose2d w_l = j == 0 ? Pose2d{1.0, -2.0, 0.3} : RandomPose(&rng, options.agent_spread);
    scene.lidars_w.push_back(w_l);
    Pose2d received = w_l;
    if (j > 0) {
      received.x += options.pose_noise_m * rng.Gaussian();
      received.y += options.pose_noise_m * rng.Gaussian();
      received.theta =
          WrapAngle(received.theta + options.pose_noise_deg * M_PI / 180.0 * rng.Gaussian());
    }
    AgentMessage message;
    message.agent_id = j;
    message.pose = ToPlanarPose(received, 1.8);
    message.boxes = Detect(w_l, scene.objects_w, options, &rng);
    scene.messages.push_back(std::move(message));
  }
  return scene;
}

/// Translation (m) and yaw (deg) error of sender j's pose relative to the ego, X_L0_Lj.
struct PoseError {
  double metres = 0.0;
  double degrees = 0.0;
};

inline PoseError RelativeError(const SyntheticScene& scene, const CalibrationResult& result,
                               int j) {
  const Pose2d estimate = Between(FromPlanarPose(result.agents[0].corrected),
                                  FromPlanarPose(result.agents[j].corrected));
  const Pose2d truth = Between(scene.lidars_w[0], scene.lidars_w[j]);
  return {Distance(estimate, truth),
          std::abs(WrapAngle(estimate.theta - truth.theta)) * 180.0 / M_PI};
}

}  // namespace codiff::pipeline::calib::testing
