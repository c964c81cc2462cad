#include "pipeline/calib/aligner_common.h"

#include <Eigen/SVD>
#include <cmath>
#include <sstream>

#include "sim/base/error.h"

namespace codiff::pipeline::calib {

std::string InvalidMessageReason(const AgentMessage& message, const CalibrationConfig& config) {
  std::ostringstream reason;
  const sim::PlanarPose& pose = message.pose;
  if (!pose.position.allFinite() || !std::isfinite(pose.yaw)) {
    reason << "pose is not finite (" << pose.position.transpose() << ", yaw " << pose.yaw << ")";
  } else if (pose.position.head<2>().cwiseAbs().maxCoeff() > config.max_abs_coordinate) {
    reason << "pose (" << pose.position.x() << ", " << pose.position.y()
           << ") beyond max_abs_coordinate " << config.max_abs_coordinate << " m";
  }
  for (std::size_t i = 0; i < message.boxes.size() && reason.tellp() == 0; ++i) {
    const BoxMeasurement& box = message.boxes[i];
    if (!box.box.center.allFinite() || !std::isfinite(box.box.yaw)) {
      reason << "box " << i << ": centre or yaw not finite";
    } else if (box.box.center.head<2>().cwiseAbs().maxCoeff() > config.max_abs_coordinate) {
      reason << "box " << i << ": centre beyond max_abs_coordinate";
    } else if (!box.box.size.allFinite() || (box.box.size.array() < 0.0).any()) {
      reason << "box " << i << ": size (" << box.box.size.transpose() << ") negative or not finite";
    } else if (!box.variance.allFinite() || (box.variance.array() <= 0.0).any()) {
      reason << "box " << i << ": variance (" << box.variance.transpose()
             << ") not positive and finite";
    }
  }
  return reason.str();
}

CalibrationResult StartResult(const std::vector<AgentMessage>& messages,
                              const CalibrationConfig& config) {
  if (messages.empty()) throw MakeError("Calibrate: no messages (messages[0] must be the ego's)");
  CalibrationResult result;
  for (const AgentMessage& message : messages) {
    AgentCalibration agent;
    agent.agent_id = message.agent_id;
    agent.received = message.pose;
    agent.corrected = message.pose;
    const std::string reason = InvalidMessageReason(message, config);
    if (!reason.empty()) MarkFallback(Fallback::kInvalidMessage, reason, &agent);
    result.agents.push_back(std::move(agent));
  }
  if (result.agents[0].fallback == Fallback::kInvalidMessage) {
    const std::string reason = "the ego's own message is invalid: " + result.agents[0].reason;
    for (AgentCalibration& agent : result.agents) {
      MarkFallback(Fallback::kInvalidMessage, reason, &agent);
    }
  }
  return result;
}

PlanarScene ToPlanarScene(const std::vector<AgentMessage>& messages) {
  PlanarScene scene;
  scene.ego_world = FromPlanarPose(messages.at(0).pose);
  for (const AgentMessage& message : messages) {
    PlanarAgent agent;
    agent.received_e = Between(scene.ego_world, FromPlanarPose(message.pose));
    for (const BoxMeasurement& box : message.boxes) {
      agent.boxes.push_back(BoxPose(box.box));
      agent.sqrt_information.emplace_back(box.variance.cwiseSqrt().cwiseInverse());
    }
    scene.agents.push_back(std::move(agent));
  }
  return scene;
}

std::vector<Pose2d> BoxesInEgoFrame(const Pose2d& e_l, const std::vector<Pose2d>& boxes) {
  std::vector<Pose2d> boxes_e;
  boxes_e.reserve(boxes.size());
  for (const Pose2d& l_box : boxes) boxes_e.push_back(Compose(e_l, l_box));
  return boxes_e;
}

void FinishResult(const PlanarScene& scene, const std::vector<Pose2d>& estimates_e,
                  CalibrationResult* result) {
  for (std::size_t j = 1; j < result->agents.size(); ++j) {
    AgentCalibration& agent = result->agents[j];
    if (agent.fallback != Fallback::kNone) {
      agent.corrected = agent.received;
      continue;
    }
    agent.corrected =
        ToPlanarPose(Compose(scene.ego_world, estimates_e[j]), agent.received.position.z());
  }
}

PoseGraphOptions ToPoseGraphOptions(const CalibrationConfig& config) {
  PoseGraphOptions options;
  options.max_iterations = config.max_iterations;
  options.robust_loss = config.robust_loss;
  options.robust_scale = config.robust_scale;
  return options;
}

void MarkFallback(Fallback fallback, std::string reason, AgentCalibration* agent) {
  agent->fallback = fallback;
  agent->reason = std::move(reason);
  agent->corrected = agent->received;
}

double MatchedSpread(const std::vector<Pose2d>& ego_boxes,
                     const std::vector<std::pair<int, int>>& matches) {
  if (matches.empty()) return 0.0;
  Eigen::MatrixX2d centres(static_cast<Eigen::Index>(matches.size()), 2);
  for (std::size_t i = 0; i < matches.size(); ++i) {
    const Pose2d& box = ego_boxes[matches[i].first];
    centres.row(static_cast<Eigen::Index>(i)) << box.x, box.y;
  }
  centres.rowwise() -= centres.colwise().mean();
  const Eigen::JacobiSVD<Eigen::MatrixX2d> svd(centres);
  return svd.singularValues()(1) / std::sqrt(static_cast<double>(matches.size()));
}

}  // namespace codiff::pipeline::calib
