#include "pipeline/cooperative/defence.h"

#include <cmath>
#include <cstring>

#include "pipeline/cooperative/fusion.h"
#include "sim/base/error.h"
#include "sim/sumo_convert.h"

namespace codiff::pipeline {

namespace {

// FNV-1a over raw bytes (the content of a message, for spotting replays).
class Hash {
 public:
  template <typename T>
  void Add(const T* data, std::size_t n) {
    const auto* bytes = reinterpret_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n * sizeof(T); ++i) value_ = (value_ ^ bytes[i]) * 0x100000001b3ULL;
  }
  std::uint64_t value() const { return value_; }

 private:
  std::uint64_t value_ = 0xcbf29ce484222325ULL;
};

std::uint64_t ContentHash(const sim::PlanarPose& pose, const MessageContent& content) {
  Hash h;
  h.Add(pose.position.data(), 3);
  h.Add(&pose.yaw, 1);
  for (const Detection& d : content.boxes) {
    h.Add(d.box.center.data(), 3);
    h.Add(d.box.size.data(), 3);
    h.Add(&d.box.yaw, 1);
    h.Add(&d.score, 1);
  }
  if (content.cloud != nullptr) {
    h.Add(content.cloud->x.data(), content.cloud->size());
    h.Add(content.cloud->y.data(), content.cloud->size());
    h.Add(content.cloud->z.data(), content.cloud->size());
  }
  return h.value();
}

bool Finite(const sim::PlanarPose& p) { return p.position.allFinite() && std::isfinite(p.yaw); }

// "" or why the boxes cannot be used.
std::string BoxProblem(const std::vector<Detection>& boxes, const DefenceConfig& c) {
  for (const Detection& d : boxes) {
    if (!d.box.center.allFinite() || !d.box.size.allFinite() || !std::isfinite(d.box.yaw) ||
        !std::isfinite(d.score) || !d.variance.allFinite()) {
      return "non-finite box";
    }
    const Eigen::Vector3d& s = d.box.size;
    const bool plausible = s.minCoeff() >= c.min_side_m && s.x() <= c.max_length_m &&
                           s.y() <= c.max_width_m && s.z() <= c.max_height_m && d.score >= 0 &&
                           d.score <= 1 && d.variance.minCoeff() >= 0 &&
                           d.variance.maxCoeff() <= c.max_variance;
    if (!plausible) return "implausible box";
  }
  return "";
}

bool FinitePoints(const lidar::PointCloud* cloud) {
  if (cloud == nullptr) return true;
  for (std::size_t i = 0; i < cloud->size(); ++i) {
    if (!std::isfinite(cloud->x[i]) || !std::isfinite(cloud->y[i]) || !std::isfinite(cloud->z[i])) {
      return false;
    }
  }
  return true;
}

}  // namespace

void DefenceConfig::Validate(const std::string& source) const {
  auto require = [&](bool ok, const char* field, const char* expectation) {
    if (!ok) throw MakeError(source, ": 'defence.", field, "': expected ", expectation);
  };
  require(policy == "off" || policy == "reject" || policy == "drop" || policy == "both", "policy",
          "off | reject | drop | both");
  require(max_range_m > 0 && range_slack_m >= 0, "max_range_m", "> 0 (slack >= 0)");
  require(min_side_m > 0 && max_length_m > min_side_m && max_width_m > min_side_m &&
              max_height_m > min_side_m,
          "max_length_m", "box limits with 0 < min_side_m < every maximum");
  require(refuted_fraction > 0 && refuted_fraction <= 1, "refuted_fraction", "in (0, 1]");
  require(reject_box_fraction >= 0 && reject_box_fraction <= 1 && reject_point_fraction >= 0 &&
              reject_point_fraction <= 1,
          "reject_box_fraction", "fractions in [0, 1]");
  require(noise_sigmas >= 0 && noise_sigmas <= 10, "noise_sigmas", "in [0, 10]");
  require(min_observed_cells >= 1 && reject_min_boxes >= 1 && reject_min_points >= 1,
          "min_observed_cells", "counts >= 1");
  const FreeSpaceConfig& f = free_space;
  require(f.cell > 0 && f.extent > f.cell && f.extent <= 500 && f.body_low < f.body_high &&
              f.core > 0 && f.core <= 0.5 && f.box_clearance >= 0 && f.point_clearance >= 0 &&
              f.box_clearance <= 10 && f.point_clearance <= 10,
          "free_space",
          "cell > 0, cell < extent <= 500, body_low < body_high, core in (0, 0.5], "
          "clearances 0..10 cells");
}

MessageGuard::MessageGuard(const DefenceConfig& config, int max_delay_frames, double range_m)
    : config_(config),
      max_delay_frames_(max_delay_frames),
      range_m_(range_m > 0 ? range_m : config.max_range_m) {}

std::string MessageGuard::Admit(const Message& message, const MessageContent& content,
                                const sim::PlanarPose& ego_pose, std::int64_t now) {
  const sim::Transmission& t = message.transmission;
  if (!Finite(t.noisy_pose)) return "non-finite pose";
  if (std::string box = BoxProblem(content.boxes, config_); !box.empty()) return box;
  if (!FinitePoints(content.cloud)) return "non-finite points";
  if (Finite(ego_pose) && (t.noisy_pose.position - ego_pose.position).head<2>().norm() >
                              range_m_ + config_.range_slack_m) {
    return "pose out of range";
  }
  Seen& seen = seen_[message.sender];
  // Stamps older than the delay bound are refused anyway: forget them.
  seen.stamps.erase(seen.stamps.begin(), seen.stamps.lower_bound(now - max_delay_frames_));
  const bool new_stamp = seen.stamps.insert(t.stamp).second;
  const bool new_content = seen.contents.insert(ContentHash(t.noisy_pose, content)).second;
  if (t.stamp > now) return "stamp in the future";
  if (now - t.stamp > max_delay_frames_) return "stale stamp";
  if (t.held) return "";  // what the ego already has, not a new arrival
  if (!new_stamp) return "replayed stamp";
  if (!new_content) return "replayed content";
  return "";
}

namespace {

// How many cells a sender's claim may be off under the channel's pose noise (PoseNoise):
// noise_sigmas standard deviations of its displacement, rounded up; 0 without noise.
class Margin {
 public:
  Margin(const FreeSpaceConfig& map, const DefenceConfig& config, const PoseNoise& noise,
         const Eigen::Vector2d& sender_in_ego)
      : cells_per_sigma_(config.noise_sigmas / map.cell),
        constant_(2 * noise.sigma_t_m * noise.sigma_t_m +
                  noise.sigma_r_rad * noise.sigma_r_rad * sender_in_ego.squaredNorm()),
        per_range_(2 * noise.sigma_r_rad * noise.sigma_r_rad) {}

  /// For a claim at (x, y) in the sender's L.
  int Cells(double x, double y) const {
    if (constant_ == 0 && per_range_ == 0) return 0;
    const double sigma = std::sqrt(constant_ + per_range_ * (x * x + y * y));
    return static_cast<int>(std::min(255.0, std::ceil(cells_per_sigma_ * sigma)));
  }

 private:
  double cells_per_sigma_, constant_, per_range_;
};

}  // namespace

Screening Screen(const FreeSpaceMap& map, const sim::PlanarPose& ego_pose,
                 const sim::PlanarPose& sender_pose, const MessageContent& content,
                 const DefenceConfig& config, const PoseNoise& noise) {
  Screening s;
  s.cloud = content.cloud;
  const Eigen::Isometry3d X_E_L = EgoFromSender(ego_pose, sender_pose);
  const double yaw_E_L = sim::WrapAngle(sender_pose.yaw - ego_pose.yaw);
  const bool drop = config.policy == "drop" || config.policy == "both";
  const Margin margin(map.config(), config, noise, X_E_L.translation().head<2>());
  for (const Detection& d : content.boxes) {
    const FreeSpaceMap::BoxEvidence e =
        map.Evaluate(TransformDetection(d, X_E_L, yaw_E_L).box,
                     margin.Cells(d.box.center.x(), d.box.center.y()));
    const bool tested = e.observed >= config.min_observed_cells;
    const bool refuted = tested && e.refuted >= config.refuted_fraction * e.cells;
    if (d.score >= config.min_score) {
      s.tested_boxes += tested ? 1 : 0;
      s.refuted_boxes += refuted ? 1 : 0;
    }
    if (refuted && drop) {
      ++s.dropped_boxes;
      continue;
    }
    s.boxes.push_back(d);
  }
  std::vector<std::size_t> keep;
  if (content.cloud != nullptr) {
    const lidar::PointCloud& c = *content.cloud;
    const Eigen::Isometry3f X = X_E_L.cast<float>();
    const double h = map.sensor_height(), lo = map.config().body_low, hi = map.config().object_high;
    keep.reserve(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) {
      const Eigen::Vector3f p = X * Eigen::Vector3f(c.x[i], c.y[i], c.z[i]);
      const double height = p.z() + h;
      bool refuted = false;
      if (height >= lo && height <= hi && map.At(p.x(), p.y()) != FreeSpaceMap::Cell::kUnknown) {
        ++s.tested_points;
        refuted = map.RefutesPoint(p.x(), p.y(), height, margin.Cells(c.x[i], c.y[i]));
        s.refuted_points += refuted ? 1 : 0;
      }
      if (!(refuted && drop)) keep.push_back(i);
    }
    if (keep.size() < c.size()) {
      s.owned = std::make_shared<lidar::PointCloud>();
      s.owned->Reserve(keep.size());
      for (const std::size_t i : keep) {
        s.owned->Add(c.x[i], c.y[i], c.z[i], c.intensity[i], c.ring[i], c.time[i], c.label[i]);
      }
      s.cloud = s.owned.get();
    }
  }
  const bool reject = config.policy == "reject" || config.policy == "both";
  const bool by_boxes = s.refuted_boxes >= config.reject_min_boxes &&
                        s.refuted_boxes >= config.reject_box_fraction * s.tested_boxes;
  const bool by_points = s.tested_points >= config.reject_min_points &&
                         s.refuted_points >= config.reject_point_fraction * s.tested_points;
  if (reject && by_boxes) s.reject = "boxes in free space";
  if (reject && !by_boxes && by_points) s.reject = "points in free space";
  return s;
}

bool SenderPositionRefuted(const FreeSpaceMap& map, const sim::PlanarPose& ego_pose,
                           const sim::PlanarPose& sender_pose, const DefenceConfig& config,
                           const PoseNoise& noise) {
  const Eigen::Isometry3d X_E_L = EgoFromSender(ego_pose, sender_pose);
  Box3d footprint;
  footprint.center = X_E_L.translation();
  footprint.size = {3.6, 1.5, 1.5};
  footprint.yaw = sim::WrapAngle(sender_pose.yaw - ego_pose.yaw);
  const Margin margin(map.config(), config, noise, X_E_L.translation().head<2>());
  const FreeSpaceMap::BoxEvidence e = map.Evaluate(footprint, margin.Cells(0, 0));
  return e.observed >= config.min_observed_cells && e.refuted >= config.refuted_fraction * e.cells;
}

Verdict Judge(const FreeSpaceMap& map, const sim::PlanarPose& ego_pose,
              const sim::PlanarPose& received, const calib::AgentCalibration& c, bool vehicle,
              const MessageContent& content, const DefenceConfig& config, const PoseNoise& noise) {
  const auto judge = [&](const sim::PlanarPose& pose) {
    Verdict v;
    v.pose = pose;
    v.screening = Screen(map, ego_pose, pose, content, config, noise);
    v.reason = v.screening.reject;
    if (v.reason.empty() && vehicle && SenderPositionRefuted(map, ego_pose, pose, config, noise)) {
      v.reason = "sender position in free space";
    }
    return v;
  };
  Verdict v = judge(c.corrected);
  if (c.fallback == calib::Fallback::kImplausibleCorrection) {
    v.reason = "implausible correction";
    return v;
  }
  // The calibrated pose is refuted: the calibration may be what is wrong, not the message.
  const bool calibrated =
      c.corrected.position != received.position || c.corrected.yaw != received.yaw;
  if (!v.reason.empty() && calibrated) {
    Verdict as_received = judge(received);
    if (as_received.reason.empty()) {
      as_received.calibration_refuted = true;
      return as_received;
    }
  }
  return v;
}

void DefenceStats::Count(bool attacked_message, const std::string& reason) {
  (attacked_message ? attacked : honest) += 1;
  if (reason.empty()) return;
  (attacked_message ? attacked_rejected : honest_rejected) += 1;
  ++(attacked_message ? attacked_reasons : honest_reasons)[reason];
}

void DefenceStats::Screened(bool attacked_message, const Screening& s, bool calibration_refuted) {
  const auto fraction = [](std::int64_t part, std::int64_t whole) {
    return whole ? static_cast<double>(part) / whole : 0.0;
  };
  (attacked_message ? attacked_boxes_dropped : honest_boxes_dropped) += s.dropped_boxes;
  (attacked_message ? attacked_calibrations_refuted : honest_calibrations_refuted) +=
      calibration_refuted ? 1 : 0;
  (attacked_message ? attacked_refuted : honest_refuted)
      .push_back(fraction(s.refuted_boxes, s.tested_boxes));
  (attacked_message ? attacked_points_refuted : honest_points_refuted)
      .push_back(fraction(s.refuted_points, s.tested_points));
}

}  // namespace codiff::pipeline
