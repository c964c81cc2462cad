#include "pipeline/drive/tracker.h"

#include <Eigen/Dense>
#include <cmath>
#include <utility>

#include "pipeline/calib/hungarian.h"
#include "pipeline/drive/field_checks.h"
#include "sim/base/error.h"

namespace codiff::pipeline::drive {
namespace {

// How many σ of its speed a track must move at before its velocity decides its heading.
constexpr double kHeadingSigmas = 5.0;

// Wraps an angle to (-π, π].
double WrapAngle(double angle) {
  double wrapped = std::remainder(angle, 2.0 * M_PI);
  if (wrapped <= -M_PI) wrapped += 2.0 * M_PI;
  return wrapped;
}

// The box's yaw or its reverse, whichever is nearer `reference`: a detector's heading is only
// trustworthy modulo π.
double NearestAxis(double yaw, double reference) {
  const double difference = WrapAngle(yaw - reference);
  if (difference > M_PI / 2.0) return WrapAngle(yaw - M_PI);
  if (difference < -M_PI / 2.0) return WrapAngle(yaw + M_PI);
  return yaw;
}

void RequirePositive(const std::string& source, const char* field, double value) {
  drive::RequirePositive(source, "tracker", field, value);
}

void RequireFraction(const std::string& source, const char* field, double value) {
  if (!(value > 0.0 && value <= 1.0)) {
    throw MakeError(source, ": tracker field '", field, "' must be in (0, 1], got ", value);
  }
}

void RequireAtLeast(const std::string& source, const char* field, int value, int minimum) {
  if (value < minimum) {
    throw MakeError(source, ": tracker field '", field, "' must be >= ", minimum, ", got ", value);
  }
}

// Whether `point` lies on the track's footprint (its box of length x width about its centre).
bool OnFootprint(const Track& track, const Eigen::Vector2d& point) {
  const Eigen::Vector2d offset = point - track.position;
  const double c = std::cos(track.yaw), s = std::sin(track.yaw);
  return std::fabs(c * offset.x() + s * offset.y()) <= 0.5 * track.length &&
         std::fabs(-s * offset.x() + c * offset.y()) <= 0.5 * track.width;
}

void CheckObservation(const Observation& o, std::size_t index) {
  if (!o.center.allFinite() || !std::isfinite(o.yaw)) {
    throw MakeError("tracker: observation ", index, " has a non-finite centre or yaw");
  }
  if (!(o.length > 0.0) || !(o.width > 0.0) || !std::isfinite(o.length) ||
      !std::isfinite(o.width)) {
    throw MakeError("tracker: observation ", index, " must have a positive finite size, got ",
                    o.length, " x ", o.width);
  }
  if (!(o.score >= 0.0 && o.score <= 1.0)) {
    throw MakeError("tracker: observation ", index, " score must be in [0, 1], got ", o.score);
  }
}

}  // namespace

void TrackerConfig::Validate(const std::string& source) const {
  RequirePositive(source, "process_noise", process_noise);
  RequirePositive(source, "measurement_sigma", measurement_sigma);
  RequirePositive(source, "initial_velocity_sigma", initial_velocity_sigma);
  RequirePositive(source, "gate", gate);
  if (!(min_birth_score >= 0.0 && min_birth_score <= 1.0)) {
    throw MakeError(source, ": tracker field 'min_birth_score' must be in [0, 1], got ",
                    min_birth_score);
  }
  RequireAtLeast(source, "confirm_hits", confirm_hits, 1);
  RequireAtLeast(source, "max_misses", max_misses, 0);
  RequireAtLeast(source, "max_tentative_misses", max_tentative_misses, 0);
  RequireNonNegative(source, "tracker", "moving_speed", moving_speed);
  RequireFraction(source, "yaw_smoothing", yaw_smoothing);
  RequireFraction(source, "size_smoothing", size_smoothing);
}

Tracker::Tracker(TrackerConfig config) : config_(std::move(config)) {
  config_.Validate("tracker config");
}

std::vector<Track> Tracker::Confirmed() const {
  std::vector<Track> confirmed;
  for (const Track& track : tracks_) {
    if (track.confirmed) confirmed.push_back(track);
  }
  return confirmed;
}

const std::vector<Track>& Tracker::Update(double t, const std::vector<Observation>& observations) {
  if (!std::isfinite(t) || (started_ && t < time_)) {
    throw MakeError("tracker: tick time must be finite and not before the previous tick (", time_,
                    " s), got ", t);
  }
  for (std::size_t i = 0; i < observations.size(); ++i) CheckObservation(observations[i], i);
  Predict(started_ ? t - time_ : 0.0);
  time_ = t;
  started_ = true;

  const std::vector<int> match = Associate(observations);
  std::vector<bool> taken(observations.size(), false);
  std::vector<Track> kept;
  for (std::size_t k = 0; k < tracks_.size(); ++k) {
    Track& track = tracks_[k];
    if (match[k] >= 0) {
      taken[match[k]] = true;
      Correct(observations[match[k]], &track);
    } else {
      ++track.misses;
    }
    const int allowed = track.confirmed ? config_.max_misses : config_.max_tentative_misses;
    if (track.misses <= allowed) kept.push_back(std::move(track));
  }
  tracks_ = std::move(kept);
  const std::size_t existing = tracks_.size();
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (taken[i] || observations[i].score < config_.min_birth_score) continue;
    // Two objects cannot overlap: an observation on a track's footprint is that track's, seen
    // outside its gate (a noise outlier), not a new object.
    bool on_track = false;
    for (std::size_t k = 0; k < existing && !on_track; ++k) {
      on_track = OnFootprint(tracks_[k], observations[i].center);
    }
    if (!on_track) Birth(observations[i]);
  }
  return tracks_;
}

void Tracker::Predict(double dt) {
  if (dt <= 0.0) return;
  Eigen::Matrix4d f = Eigen::Matrix4d::Identity();
  f(0, 2) = dt;
  f(1, 3) = dt;
  // The continuous white-acceleration model integrated over dt, per axis.
  const double q = config_.process_noise;
  Eigen::Matrix4d noise = Eigen::Matrix4d::Zero();
  for (int axis = 0; axis < 2; ++axis) {
    noise(axis, axis) = q * dt * dt * dt / 3.0;
    noise(axis, axis + 2) = noise(axis + 2, axis) = q * dt * dt / 2.0;
    noise(axis + 2, axis + 2) = q * dt;
  }
  for (Track& track : tracks_) {
    track.position += dt * track.velocity;
    track.covariance = f * track.covariance * f.transpose() + noise;
  }
}

std::vector<int> Tracker::Associate(const std::vector<Observation>& observations) const {
  const int rows = static_cast<int>(tracks_.size());
  const int cols = static_cast<int>(observations.size());
  const double r = config_.measurement_sigma * config_.measurement_sigma;
  // A pair inside the gate is worth gate - d² > 0, one outside 0 (and is dropped below): the
  // maximum total is the least Σ d² over the matched pairs plus `gate` per unmatched track.
  Eigen::MatrixXd similarity = Eigen::MatrixXd::Zero(rows, cols);
  Eigen::MatrixXd distance2 = Eigen::MatrixXd::Zero(rows, cols);
  for (int k = 0; k < rows; ++k) {
    const Eigen::Matrix2d s =
        tracks_[k].covariance.topLeftCorner<2, 2>() + r * Eigen::Matrix2d::Identity();
    const Eigen::Matrix2d s_inverse = s.inverse();
    for (int i = 0; i < cols; ++i) {
      const Eigen::Vector2d innovation = observations[i].center - tracks_[k].position;
      distance2(k, i) = innovation.dot(s_inverse * innovation);
      if (distance2(k, i) <= config_.gate) similarity(k, i) = config_.gate - distance2(k, i);
    }
  }
  std::vector<int> match = calib::MaximumWeightAssignment(similarity);
  for (int k = 0; k < rows; ++k) {
    if (match[k] >= 0 && distance2(k, match[k]) > config_.gate) match[k] = -1;
  }
  return match;
}

void Tracker::Correct(const Observation& observation, Track* track) const {
  const double r = config_.measurement_sigma * config_.measurement_sigma;
  Eigen::Vector4d state;
  state << track->position, track->velocity;
  const Eigen::Matrix4d& p = track->covariance;
  const Eigen::Matrix2d s = p.topLeftCorner<2, 2>() + r * Eigen::Matrix2d::Identity();
  const Eigen::Matrix<double, 4, 2> gain = p.leftCols<2>() * s.inverse();
  state += gain * (observation.center - track->position);
  // Joseph form: stays symmetric positive definite under rounding.
  Eigen::Matrix4d i_kh = Eigen::Matrix4d::Identity();
  i_kh.leftCols<2>() -= gain;
  track->covariance = i_kh * p * i_kh.transpose() + r * gain * gain.transpose();
  track->position = state.head<2>();
  track->velocity = state.tail<2>();

  // Heading: a clearly moving track points along its velocity (this resolves a box's front/back
  // ambiguity); otherwise the boxes alone, modulo π, steer it. "Clearly" is kHeadingSigmas σ of
  // the speed: at the defaults a stopped track's velocity noise is about 0.8 m/s per axis, and
  // its speed exceeds k σ with probability e^(-k²/2) (Rayleigh): 1 % of ticks for k = 3, half of
  // them pointing backwards; 4e-6 for k = 5.
  const double speed = track->velocity.norm();
  if (speed > config_.moving_speed) {
    const Eigen::Vector2d direction = track->velocity / speed;
    const double speed_sigma =
        std::sqrt(direction.dot(track->covariance.bottomRightCorner<2, 2>() * direction));
    const double heading = std::atan2(direction.y(), direction.x());
    if (speed > kHeadingSigmas * speed_sigma &&
        std::fabs(WrapAngle(track->yaw - heading)) > M_PI / 2.0) {
      track->yaw = WrapAngle(track->yaw + M_PI);
    }
  }
  const double yaw = NearestAxis(observation.yaw, track->yaw);
  track->yaw = WrapAngle(track->yaw + config_.yaw_smoothing * WrapAngle(yaw - track->yaw));
  track->length += config_.size_smoothing * (observation.length - track->length);
  track->width += config_.size_smoothing * (observation.width - track->width);
  ++track->hits;
  track->misses = 0;
  track->confirmed = track->confirmed || track->hits >= config_.confirm_hits;
  track->source_id = observation.source_id;
}

void Tracker::Birth(const Observation& observation) {
  Track track;
  track.id = next_id_++;
  track.position = observation.center;
  const double r = config_.measurement_sigma * config_.measurement_sigma;
  const double v = config_.initial_velocity_sigma * config_.initial_velocity_sigma;
  track.covariance.diagonal() << r, r, v, v;
  track.yaw = WrapAngle(observation.yaw);
  track.length = observation.length;
  track.width = observation.width;
  track.hits = 1;
  track.confirmed = config_.confirm_hits <= 1;
  track.source_id = observation.source_id;
  tracks_.push_back(std::move(track));
}

}  // namespace codiff::pipeline::drive
