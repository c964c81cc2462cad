#pragma once
// Internal to codiff_calib: the stages the aligners share — message validation, moving messages
// into the ego's frame, and (for pcm and roco) "matches → pose graph → checks → poses".
//
// The ego frame E is the ego's LiDAR frame at its received pose X_W_L0; every agent's received
// pose becomes X_E_Lj = X_W_L0⁻¹ X_W_Lj, and the result goes back to the world as X_W_L0 X_E_Lj'.

#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/calib/box_graph.h"
#include "pipeline/calib/pose_graph.h"
#include "pipeline/calib/se2.h"

namespace codiff::pipeline::calib {

/// One message in the plane: its received pose in E and its boxes in its own LiDAR frame.
struct PlanarAgent {
  Pose2d received_e;                              ///< X_E_Lj from the received poses
  std::vector<Pose2d> boxes;                      ///< X_Lj_Ob
  std::vector<Eigen::Vector3d> sqrt_information;  ///< per box: (1/σx, 1/σy, 1/σθ)
};

/// All messages in the plane; agents[0] is the ego (received_e = identity).
struct PlanarScene {
  Pose2d ego_world;  ///< X_W_L0 as received
  std::vector<PlanarAgent> agents;
};

/// Why the message cannot be used, or "" when it can.
std::string InvalidMessageReason(const AgentMessage& message, const CalibrationConfig& config);

/// The result with every agent at its received pose; invalid senders are marked (all senders,
/// if the ego's own message is invalid).
/// @throws codiff::Error if `messages` is empty.
CalibrationResult StartResult(const std::vector<AgentMessage>& messages,
                              const CalibrationConfig& config);

/// The messages in the plane (invalid ones too, unused).
PlanarScene ToPlanarScene(const std::vector<AgentMessage>& messages);

/// The boxes of an agent moved into E with the agent pose `e_l` (= X_E_L).
std::vector<Pose2d> BoxesInEgoFrame(const Pose2d& e_l, const std::vector<Pose2d>& boxes);

/// Writes `corrected` from the planar estimates X_E_Lj of the agents that did not fall back.
void FinishResult(const PlanarScene& scene, const std::vector<Pose2d>& estimates_e,
                  CalibrationResult* result);

/// The solver options for a config.
PoseGraphOptions ToPoseGraphOptions(const CalibrationConfig& config);

/// Sets fallback and reason of one agent (matches are kept for diagnosis).
void MarkFallback(Fallback fallback, std::string reason, AgentCalibration* agent);

/// kDegenerateGeometry test: the RMS spread of the matched ego boxes' centres across their
/// principal direction — the smaller singular value of the centred n × 2 matrix over √n — is
/// below `min_spread_m`. Such a set is a row of objects (a queue in one lane): a row is
/// self-similar under a shift along itself by one spacing, so an association off by one slot
/// looks as consistent as the right one, and the pose along the row cannot be trusted.
/// @return the spread (m).
double MatchedSpread(const std::vector<Pose2d>& ego_boxes,
                     const std::vector<std::pair<int, int>>& matches);

/// Matches the ego's boxes (rows) to one agent's boxes (columns), both in E.
using BoxMatcher = std::function<BoxMatches(const std::vector<Pose2d>& ego_boxes_e,
                                            const std::vector<Pose2d>& agent_boxes_e)>;

/// pcm and roco: for 1 + rematch_rounds rounds, match every valid sender to the ego with
/// `matcher` (its boxes moved into E with the current estimate), drop senders with too few or
/// degenerate matches, solve one pose graph over the rest (objects = matched ego boxes, agent
/// priors from the received poses), drop senders with implausible corrections and re-solve
/// without them.
CalibrationResult MatchAndSolve(const std::vector<AgentMessage>& messages,
                                const CalibrationConfig& config, const BoxMatcher& matcher);

/// Factories of the aligners that live in their own files.
std::unique_ptr<Aligner> MakePcmAligner(const CalibrationConfig& config);
std::unique_ptr<Aligner> MakeCoAlignAligner(const CalibrationConfig& config);
std::unique_ptr<Aligner> MakeRoCoAligner(const CalibrationConfig& config);

}  // namespace codiff::pipeline::calib
