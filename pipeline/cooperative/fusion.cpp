#include "pipeline/cooperative/fusion.h"

#include <algorithm>
#include <cmath>

#include "pipeline/calib/se2.h"
#include "pipeline/detector/nms.h"
#include "sim/base/random.h"
#include "sim/sumo_convert.h"

namespace codiff::pipeline {

namespace {

struct Relative {
  Eigen::Isometry3d X_E_L;
  double yaw = 0.0;
};

Relative RelativeTo(const sim::PlanarPose& ego, const sim::PlanarPose& other) {
  return {EgoFromSender(ego, other), sim::WrapAngle(other.yaw - ego.yaw)};
}

}  // namespace

Eigen::Isometry3d EgoFromSender(const sim::PlanarPose& ego_pose,
                                const sim::PlanarPose& sender_pose) {
  return ego_pose.ToIsometry().inverse() * sender_pose.ToIsometry();
}

std::pair<double, double> RelativePoseError(const sim::PlanarPose& ego_a,
                                            const sim::PlanarPose& j_a,
                                            const sim::PlanarPose& ego_b,
                                            const sim::PlanarPose& j_b) {
  const Relative a = RelativeTo(ego_a, j_a), b = RelativeTo(ego_b, j_b);
  return {(a.X_E_L.translation() - b.X_E_L.translation()).head<2>().norm(),
          std::abs(sim::WrapAngle(a.yaw - b.yaw)) * 180.0 / M_PI};
}

Detection TransformDetection(const Detection& d, const Eigen::Isometry3d& X_E_Lj, double yaw_E_Lj) {
  Detection out = d;
  out.box.center = X_E_Lj * d.box.center;
  out.box.yaw = sim::WrapAngle(d.box.yaw + yaw_E_Lj);
  // Diagonal of R diag(σx², σy²) Rᵀ: the covariance's off-diagonal is dropped.
  const double c = std::cos(yaw_E_Lj), s = std::sin(yaw_E_Lj);
  out.variance.x() = c * c * d.variance.x() + s * s * d.variance.y();
  out.variance.y() = s * s * d.variance.x() + c * c * d.variance.y();
  return out;
}

std::vector<Detection> ExtrapolateBoxes(const std::vector<Detection>& boxes,
                                        const std::vector<Detection>& previous,
                                        const Eigen::Isometry3d& X_now_then, double step_s,
                                        double age_s, const MotionCompensation& config) {
  if (age_s <= 0 || step_s <= 0 || previous.empty()) return boxes;
  std::vector<Eigen::Vector2d> then;
  for (const Detection& d : previous) then.push_back((X_now_then * d.box.center).head<2>());
  const auto nearest = [](const Eigen::Vector2d& p, const std::vector<Eigen::Vector2d>& set) {
    std::size_t best = 0;
    for (std::size_t k = 1; k < set.size(); ++k) {
      if ((set[k] - p).squaredNorm() < (set[best] - p).squaredNorm()) best = k;
    }
    return best;
  };
  std::vector<Eigen::Vector2d> now;
  for (const Detection& d : boxes) now.push_back(d.box.center.head<2>());
  const double gate = std::min(config.gate_m, config.max_speed * step_s);
  std::vector<Detection> moved = boxes;
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    const std::size_t j = nearest(now[i], then);
    if (nearest(then[j], now) != i) continue;  // mutual nearest only
    const Eigen::Vector2d shift = now[i] - then[j];
    if (shift.norm() > gate) continue;
    const Eigen::Vector2d velocity = shift / step_s;
    if (velocity.norm() < config.min_speed) continue;
    moved[i].box.center.head<2>() += velocity * age_s;
  }
  return moved;
}

std::optional<Box3d> OwnVehicle(const CooperativeFrame& frame, const AgentFrame& agent) {
  for (const sim::Actor& a : frame.actors) {
    if (a.uid != agent.actor_uid || agent.actor_uid < 0) continue;
    Box3d box;
    box.center = agent.lidar.ToIsometry().inverse() * a.center;
    box.size = a.size + Eigen::Vector3d(0.4, 0.4, 0.0);
    box.yaw = a.yaw - agent.lidar.yaw;
    return box;
  }
  return std::nullopt;
}

std::vector<Detection> DropOwnVehicle(std::vector<Detection> boxes, const Box3d& own_vehicle) {
  const Eigen::Rotation2Dd to_own(-own_vehicle.yaw);
  const auto inside = [&](const Detection& d) {
    const Eigen::Vector2d local =
        to_own * (d.box.center.head<2>() - own_vehicle.center.head<2>()).eval();
    return std::abs(local.x()) <= 0.5 * own_vehicle.size.x() &&
           std::abs(local.y()) <= 0.5 * own_vehicle.size.y();
  };
  boxes.erase(std::remove_if(boxes.begin(), boxes.end(), inside), boxes.end());
  return boxes;
}

std::vector<Detection> PlaceDetections(const sim::PlanarPose& ego_pose,
                                       const sim::PlanarPose& sender_pose,
                                       const std::vector<Detection>& boxes) {
  const Relative r = RelativeTo(ego_pose, sender_pose);
  std::vector<Detection> placed;
  placed.reserve(boxes.size());
  for (const Detection& d : boxes) placed.push_back(TransformDetection(d, r.X_E_L, r.yaw));
  return placed;
}

std::vector<Detection> LateFusion(const sim::PlanarPose& ego_pose,
                                  const std::vector<Detection>& ego_boxes,
                                  const std::vector<PlacedDetections>& others,
                                  const PostprocessConfig& postprocess) {
  std::vector<Detection> all = ego_boxes;
  for (const PlacedDetections& other : others) {
    const std::vector<Detection> placed = PlaceDetections(ego_pose, other.pose, *other.boxes);
    all.insert(all.end(), placed.begin(), placed.end());
  }
  std::vector<Box3d> boxes;
  std::vector<float> scores;
  for (const Detection& d : all) {
    boxes.push_back(d.box);
    scores.push_back(static_cast<float>(d.score));
  }
  std::vector<Detection> fused;
  for (const int i : RotatedNms(boxes, scores, postprocess.nms_iou, postprocess.max_detections)) {
    fused.push_back(all[i]);
  }
  return fused;
}

std::vector<Detection> WithLateBeyondGrid(std::vector<Detection> inside,
                                          const std::vector<Detection>& late, const BevRange& grid,
                                          double nms_iou) {
  for (const Detection& d : late) {
    if (grid.Contains(d.box.center.x(), d.box.center.y())) continue;
    const bool overlaps = std::any_of(inside.begin(), inside.end(), [&](const Detection& kept) {
      return BevIou(kept.box, d.box) > nms_iou;
    });
    if (!overlaps) inside.push_back(d);
  }
  return inside;
}

DetectorSample EarlyFusionSample(const sim::PlanarPose& ego_pose,
                                 const lidar::PointCloud& ego_cloud, double ego_sensor_height,
                                 const std::vector<PlacedCloud>& others) {
  DetectorSample s = MakeSample(ego_cloud, ego_sensor_height);
  const float h = static_cast<float>(ego_sensor_height);
  for (const PlacedCloud& other : others) {
    const Eigen::Isometry3f X = RelativeTo(ego_pose, other.pose).X_E_L.cast<float>();
    const lidar::PointCloud& c = *other.cloud;
    for (std::size_t i = 0; i < c.size(); ++i) {
      const Eigen::Vector3f p = X * Eigen::Vector3f(c.x[i], c.y[i], c.z[i]);
      s.x.push_back(p.x()), s.y.push_back(p.y()), s.z.push_back(p.z() + h);
      s.intensity.push_back(c.intensity[i]);
    }
  }
  return s;
}

DetectorSample FusedTrainingSample(const CooperativeFrame& frame, std::size_t ego_index,
                                   const DetectorConfig& config, double range) {
  const AgentFrame& ego = frame.agents.at(ego_index);
  const double h = SensorHeight(ego);
  std::vector<PlacedCloud> others;
  std::vector<bool> included(frame.agents.size(), false);
  included[ego_index] = true;
  for (std::size_t a = 0; a < frame.agents.size(); ++a) {
    const AgentFrame& other = frame.agents[a];
    if (a == ego_index) continue;
    const double distance = (other.lidar.position - ego.lidar.position).head<2>().norm();
    if (range > 0 && distance > range) continue;
    others.push_back({other.lidar, &other.cloud});
    included[a] = true;
  }
  DetectorSample s = EarlyFusionSample(ego.lidar, ego.cloud, h, others);
  s.boxes = TrainingBoxes(frame, ego_index, config, included);
  return s;
}

namespace {

// feature_frame "ego": the sweep moved into the ego's G by the pose it came with, which becomes
// the identity (heights above the ground stay as they are).
void MoveIntoEgoFrame(std::vector<float>* x, std::vector<float>* y, double* x_m, double* y_m,
                      double* yaw) {
  const float c = static_cast<float>(std::cos(*yaw)), s = static_cast<float>(std::sin(*yaw));
  Eigen::Matrix2f R;
  R << c, -s, s, c;
  MapPlanarPoints(R, Eigen::Vector2f(static_cast<float>(*x_m), static_cast<float>(*y_m)), x, y);
  *x_m = 0.0, *y_m = 0.0, *yaw = 0.0;
}

// The delay k, in frames, of a sender's message: uniform in 0..max_delay_frames (no draw when
// that is 0).
int DrawDelay(const CooperativeSampling& sampling, Rng* rng) {
  return sampling.max_delay_frames > 0
             ? std::min(sampling.max_delay_frames,
                        static_cast<int>(rng->Uniform() * (sampling.max_delay_frames + 1)))
             : 0;
}

// The sender's sweep, as the sample's sender or its truth holds it.
template <typename Points>
void SetSweep(const AgentFrame& agent, Points* points) {
  DetectorSample sweep = MakeSample(agent.cloud, SensorHeight(agent));
  points->x = std::move(sweep.x), points->y = std::move(sweep.y), points->z = std::move(sweep.z);
  points->intensity = std::move(sweep.intensity);
}

// The sender's sweep of now placed with its true pose: what perfect calibration and time
// alignment give.
void SetTruth(const AgentFrame& now, const calib::Pose2d& world_ego,
              const CooperativeSampling& sampling, DetectorSample::Sender::Truth* t) {
  SetSweep(now, t);
  const calib::Pose2d X_true = calib::Between(world_ego, calib::FromPlanarPose(now.lidar));
  t->x_m = X_true.x, t->y_m = X_true.y, t->yaw = X_true.theta;
  if (sampling.feature_frame == FeatureFrame::kEgo)
    MoveIntoEgoFrame(&t->x, &t->y, &t->x_m, &t->y_m, &t->yaw);
}

// feature_frame "ego": the sweep moved into the ego's frame by its believed pose and, when
// `calibrated`, placed as an aligner would: the map's frame M (the believed ego frame) where the
// true pose `X_e_s` puts it, up to the aligner's `residual` error: X_e_M = X_e_s X_M_s⁻¹ ε.
void PlaceInEgoFrame(const calib::Pose2d& X_e_s, const calib::Pose2d& residual, bool calibrated,
                     DetectorSample::Sender* sender) {
  const calib::Pose2d X_e_M_believed{sender->x_m, sender->y_m, sender->yaw};
  MoveIntoEgoFrame(&sender->x, &sender->y, &sender->x_m, &sender->y_m, &sender->yaw);
  if (calibrated) {
    const calib::Pose2d X_e_M =
        calib::Compose(calib::Compose(X_e_s, calib::Inverse(X_e_M_believed)), residual);
    sender->x_m = X_e_M.x, sender->y_m = X_e_M.y, sender->yaw = X_e_M.theta;
  }
}

// Agent `a`'s message to the ego: its sweep of tick t − k when that tick is at hand, its pose
// with noise of `sigma`, and with the sampling's truth and placement. The draws are the same for
// every sender whatever frames are at hand.
DetectorSample::Sender SampledSender(const CooperativeFrame& frame, std::size_t a,
                                     const std::vector<const CooperativeFrame*>& past,
                                     const calib::Pose2d& world_ego,
                                     const CooperativeSampling& sampling, double sigma, Rng* rng) {
  const int k = DrawDelay(sampling, rng);
  const AgentFrame* then = nullptr;
  if (k > 0 && static_cast<std::size_t>(k) <= past.size() && past[k - 1] != nullptr) {
    then = past[k - 1]->FindAgent(frame.agents[a].id);
  }
  const AgentFrame& other = then != nullptr ? *then : frame.agents[a];
  DetectorSample::Sender sender;
  SetSweep(other, &sender);
  // G_j and L_j share x, y and heading: the planar relative pose of the LiDAR frames.
  const calib::Pose2d X_e_s = calib::Between(world_ego, calib::FromPlanarPose(other.lidar));
  sender.x_m = X_e_s.x + sigma * rng->Gaussian();
  sender.y_m = X_e_s.y + sigma * rng->Gaussian();
  sender.yaw = X_e_s.theta + sigma * M_PI / 180.0 * rng->Gaussian();
  sender.delay_s = then != nullptr ? frame.time - past[k - 1]->time : 0.0;
  sender.infrastructure = other.kind == sim::AgentKind::kRsu;
  if (sampling.truth) SetTruth(frame.agents[a], world_ego, sampling, &sender.truth);
  const bool calibrated = rng->Uniform() < sampling.calibrated_share;
  sender.pose_confirmed = sampling.feature_frame == FeatureFrame::kEgo && calibrated;
  const calib::Pose2d residual{sampling.residual_sigma * rng->Gaussian(),
                               sampling.residual_sigma * rng->Gaussian(),
                               sampling.residual_sigma * M_PI / 180.0 * rng->Gaussian()};
  if (sampling.feature_frame == FeatureFrame::kEgo) {
    PlaceInEgoFrame(X_e_s, residual, calibrated, &sender);
  }
  return sender;
}

}  // namespace

std::vector<const CooperativeFrame*> PastFrames(const FrameHistory& history, std::int64_t tick,
                                                int max_delay_frames) {
  std::vector<const CooperativeFrame*> past;
  for (int k = 1; k <= max_delay_frames; ++k) past.push_back(history.At(tick - k));
  return past;
}

std::vector<std::size_t> SampledSenders(const CooperativeFrame& frame, std::size_t ego_index,
                                        const CooperativeSampling& sampling) {
  const AgentFrame& ego = frame.agents.at(ego_index);
  std::vector<std::pair<double, std::size_t>> near;  // (distance, agent)
  for (std::size_t a = 0; a < frame.agents.size(); ++a) {
    const double d = (frame.agents[a].lidar.position - ego.lidar.position).head<2>().norm();
    if (a != ego_index && d <= sampling.range) near.emplace_back(d, a);
  }
  std::sort(near.begin(), near.end());
  if (near.size() > static_cast<std::size_t>(sampling.max_senders)) {
    near.resize(static_cast<std::size_t>(sampling.max_senders));
  }
  std::vector<std::size_t> senders;
  for (const auto& [distance, a] : near) senders.push_back(a);
  return senders;
}

DetectorSample CooperativeTrainingSample(const CooperativeFrame& frame, std::size_t ego_index,
                                         const DetectorConfig& config,
                                         const CooperativeSampling& sampling, std::uint64_t seed,
                                         const std::vector<const CooperativeFrame*>& past) {
  const AgentFrame& ego = frame.agents.at(ego_index);
  Rng rng(seed);
  const double sigma =
      sampling.sigma_min + rng.Uniform() * (sampling.sigma_max - sampling.sigma_min);
  DetectorSample s = MakeSample(ego.cloud, SensorHeight(ego));
  s.infrastructure = ego.kind == sim::AgentKind::kRsu;
  std::vector<bool> included(frame.agents.size(), false);
  included[ego_index] = true;
  const calib::Pose2d world_ego = calib::FromPlanarPose(ego.lidar);
  for (const std::size_t a : SampledSenders(frame, ego_index, sampling)) {
    included[a] = true;
    s.senders.push_back(SampledSender(frame, a, past, world_ego, sampling, sigma, &rng));
  }
  s.boxes = TrainingBoxes(frame, ego_index, config, included);
  return s;
}

}  // namespace codiff::pipeline
