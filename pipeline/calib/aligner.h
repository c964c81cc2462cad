#pragma once
// Pose calibration: given the ego's own message and the messages it received, estimate every
// sender's true LiDAR pose from the boxes both detected (paper §3.2, the PCM), or fall back to the
// received pose with a reason. Aligners: "none" (received poses), "pcm" (the paper: star-graph
// matching + Kuhn–Munkres + agent–object pose graph), "coalign" (CoAlign-style: distance
// clusters + pose graph), "roco" (RoCo-style: weight-blind maximum-cardinality matching + pose
// graph).
//
// Frames: W is the world; a pose X_W_L is a sender's LiDAR frame L (x forward, y left, z up) in W.
// Boxes are in the sender's L. Calibration happens in the plane (x, y, yaw); z is passed through.

#include <Eigen/Core>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/bev_box.h"
#include "pipeline/calib/pose_graph.h"
#include "sim/base/config_io.h"
#include "sim/world_state.h"

namespace codiff::pipeline::calib {

/// The aligners: received poses as they are, the paper's PCM, CoAlign-style and RoCo-style.
/// Flags and files name them none | pcm | coalign | roco (config::EnumTable below).
enum class AlignerKind { kNone, kPcm, kCoAlign, kRoCo };

struct BoxMeasurement {
  Box3d box;  ///< in the sender's LiDAR frame (x forward, y left); metres, radians
  Eigen::Vector3d variance{0.04, 0.04, 0.01};  ///< of centre x, y (m²) and yaw (rad²), in L
  double score = 1.0;                          ///< detector confidence (not used to match)
  int truth_uid = -1;  ///< the true actor, for measuring only: never used to match
};

struct AgentMessage {
  int agent_id = 0;
  sim::PlanarPose pose;  ///< the sender's LiDAR pose X_W_L as received (noisy)
  std::vector<BoxMeasurement> boxes;
};

/// Why an agent kept its received pose.
enum class Fallback {
  kNone,                   ///< calibrated
  kInvalidMessage,         ///< non-finite or absurd pose, negative/non-finite box or variance
  kTooFewMatches,          ///< fewer matched objects than min_matches (coalign: ≤ 3 landmarks)
  kDegenerateGeometry,     ///< matched objects nearly on one line (see min_spread_m)
  kSolverFailure,          ///< Ceres did not converge or returned a non-finite pose
  kImplausibleCorrection,  ///< the correction exceeds max_correction_m / max_correction_deg
};

/// "none", "invalid_message", "too_few_matches", "degenerate_geometry", "solver_failure",
/// "implausible_correction".
const char* FallbackName(Fallback fallback);

struct AgentCalibration {
  int agent_id = 0;
  sim::PlanarPose received;   ///< X_W_L as received
  sim::PlanarPose corrected;  ///< X_W_L after calibration (= received on any fallback)
  std::vector<std::pair<int, int>> matches;  ///< (ego box index, this agent's box index)
  std::vector<double> similarities;          ///< per match (aligner-specific score)
  Fallback fallback = Fallback::kNone;
  std::string reason;  ///< human-readable detail of the fallback (empty when calibrated)
};

struct CalibrationResult {
  std::vector<AgentCalibration> agents;  ///< same order as the messages; [0] = the ego
  int iterations = 0;                    ///< Levenberg–Marquardt iterations over all solves
  std::string solver_report;             ///< Ceres' brief report of the last solve
  double milliseconds = 0.0;             ///< wall time of Calibrate()

  /// Agents (ego excluded) that fell back for this reason.
  int CountFallbacks(Fallback fallback) const;
  /// The calibration of the agent whose message had `agent_id` (one message per agent). A
  /// missing agent is a broken invariant: it aborts.
  const AgentCalibration& Of(int agent_id) const;
};

/// The names CalibrationConfig::edge_similarity takes: vector, pose. Validate checks against
/// them and the CLI's flags offer them.
const std::vector<std::string>& EdgeSimilarityNames();
/// The names CalibrationConfig::similarity takes: both, edge, distance, nearest.
const std::vector<std::string>& SimilarityNames();

struct CalibrationConfig {
  double tau1 = 0.5;    ///< Eq. 2: minimum similarity S of an accepted match
  double lambda = 1.0;  ///< Eq. 7: weight of the distance similarity
  double tau2 = 2.0;    ///< Eq. 3, m: centre distance of a candidate pair
  /// pcm's edge consistency: "vector" (heading-robust, box_graph.h) | "pose" (Eq. 4 as written).
  std::string edge_similarity = "vector";
  /// pcm's similarity S: "both" (Eq. 7) | "edge" | "distance" | "nearest" (Eq. 3's nearest box,
  /// no similarity): the terms of the paper's similarity ablation.
  std::string similarity = "both";
  int rematch_rounds = 0;  ///< pcm/roco: re-match with the corrected poses and re-solve this often
  int max_iterations = 1000;                    ///< Levenberg–Marquardt, in [1, 1000]
  RobustLoss robust_loss = RobustLoss::kHuber;  ///< on box residuals
  double robust_scale = 1.0;                    ///< of the loss, in σ of the whitened residual
  int min_matches = 3;                  ///< pcm/roco: fewer matched objects → kTooFewMatches
  double min_spread_m = 1.0;            ///< pcm/roco: see kDegenerateGeometry (aligner_common.h)
  double max_correction_m = 5.0;        ///< pcm/roco: larger translation change → implausible
  double max_correction_deg = 10.0;     ///< pcm/roco: larger yaw change → implausible
  double prior_sigma_t = 0.5;           ///< m: σ of the agent prior from the received poses
  double prior_sigma_r_deg = 0.5;       ///< deg: σ of the same prior in yaw
  double coalign_cluster_radius = 1.5;  ///< m: coalign's one-hop clustering radius
  double max_abs_coordinate = 1e4;      ///< m: a received |x| or |y| above this is absurd

  /// @throws codiff::Error naming `source` and the offending field.
  void Validate(const std::string& source) const;
};

class Aligner {
 public:
  Aligner() = default;
  Aligner(const Aligner&) = delete;
  Aligner& operator=(const Aligner&) = delete;
  Aligner(Aligner&&) = delete;
  Aligner& operator=(Aligner&&) = delete;
  virtual ~Aligner();
  virtual AlignerKind kind() const = 0;
  const char* name() const { return config::NameOf(kind()); }

  /// messages[0] is the ego's own (its pose defines the ego frame and is never changed); returns
  /// one AgentCalibration per message, in order. An invalid or unmatched sender falls back alone;
  /// the others go on.
  /// @throws codiff::Error if `messages` is empty.
  virtual CalibrationResult Calibrate(const std::vector<AgentMessage>& messages) const = 0;
};

/// When a delayed message is calibrated: at its capture tick d, against the ego's own boxes of d
/// carried to now by the ego's odometry (CarryToNow; objects that moved in between do not bias
/// it), or at its arrival, against the ego's boxes of now. Named capture | arrival.
enum class CalibrateAt { kCapture, kArrival };

/// Calibration of a delayed message at its capture tick d (robust to objects that moved while it
/// travelled): the ego calibrates the sender's boxes of d against its own boxes of d, with its
/// believed pose of d, and carries the result to now by its own motion from d to t (odometry,
/// taken as exact: over a few hundred ms an IMU drifts by centimetres):
///   P̂_e(t) · (X_e(t)⁻¹ X_e(d)) · P̂_e(d)⁻¹ · C(d)
/// `calibrated_at_d` C(d): the aligner's corrected pose in the ego's belief of d; `ego_believed_*`
/// P̂_e: the ego's own (noisy) poses; `ego_true_*` X_e: where it was (the odometry's ends). The
/// height is C(d)'s.
sim::PlanarPose CarryToNow(const sim::PlanarPose& calibrated_at_d,
                           const sim::PlanarPose& ego_believed_d,
                           const sim::PlanarPose& ego_believed_t, const sim::PlanarPose& ego_true_d,
                           const sim::PlanarPose& ego_true_t);

/// Whether `aligner` corrected the sender's pose: an aligner other than "none" that did not fall
/// back (elsewhere `calibration.corrected` is the received pose).
bool Calibrated(const Aligner& aligner, const AgentCalibration& calibration);

/// The pose to place a sender with now after `aligner` calibrated it at its capture tick d:
/// CarryToNow of its corrected pose, or its received pose unchanged where it kept that (not
/// Calibrated).
sim::PlanarPose PoseNow(const Aligner& aligner, const AgentCalibration& calibration,
                        const sim::PlanarPose& ego_believed_d,
                        const sim::PlanarPose& ego_believed_t, const sim::PlanarPose& ego_true_d,
                        const sim::PlanarPose& ego_true_t);

/// @throws codiff::Error on an invalid config.
std::unique_ptr<Aligner> MakeAligner(AlignerKind kind, const CalibrationConfig& config);

/// Whether `kind` matches boxes to calibrate (pcm, coalign, roco; not none).
inline bool Matches(AlignerKind kind) { return kind != AlignerKind::kNone; }

}  // namespace codiff::pipeline::calib

template <>
struct codiff::config::EnumTable<codiff::pipeline::calib::CalibrateAt> {
  using At = codiff::pipeline::calib::CalibrateAt;
  static constexpr std::array<std::pair<At, const char*>, 2> kNames{
      {{At::kCapture, "capture"}, {At::kArrival, "arrival"}}};
};

template <>
struct codiff::config::EnumTable<codiff::pipeline::calib::AlignerKind> {
  using Kind = codiff::pipeline::calib::AlignerKind;
  static constexpr std::array<std::pair<Kind, const char*>, 4> kNames{{{Kind::kNone, "none"},
                                                                       {Kind::kPcm, "pcm"},
                                                                       {Kind::kCoAlign, "coalign"},
                                                                       {Kind::kRoCo, "roco"}}};
};
