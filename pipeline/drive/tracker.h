#pragma once
// The tracker every perception source of a closed loop feeds (ground truth, the ego's detector, a
// cooperative fusion): per tick, boxes in the world frame in; tracks with stable ids, velocities
// and smoothed footprints out, for the planner (planner.h). Planar: x, y, yaw in the world frame W;
// metres, seconds, radians.
//
//   motion       a Kalman filter per track on [x, y, vx, vy]: constant velocity, white
//                acceleration of spectral density q (the continuous model's
//                Q = q [dt³/3 dt²/2; dt²/2 dt] per axis); it measures x, y
//   association  global nearest neighbour: the pairs inside a Mahalanobis gate, assigned
//                optimally by Kuhn–Munkres (pipeline/calib/hungarian.h)
//   life         a track is born from an unmatched observation scoring at least min_birth_score
//                and not on an existing track's footprint (two objects cannot overlap: that is
//                the track's own detection outside its gate, an outlier), confirmed at confirm_hits
//                hits, and coasts along its velocity through max_misses consecutive misses
//                (max_tentative_misses before it is confirmed); one more miss deletes it
//   footprint    yaw and size follow the boxes by exponential smoothing; a box's yaw counts modulo
//                π (detectors confuse front and back), and only a track that clearly moves turns
//                its heading to its velocity, so a stopped object's heading never follows the
//                velocity's noise
//
// The gate is Mahalanobis, on the innovation's covariance S = H P Hᵀ + R, rather than a fixed
// distance: a coasting track's gate widens as its uncertainty grows, so it is found again after a
// few misses, while a settled track's gate stays tight (about 1.7 m at the defaults), so two cars
// side by side are not confused. A fixed Euclidean gate has to choose between the two.

#include <Eigen/Core>
#include <string>
#include <vector>

namespace codiff::pipeline::drive {

/// One detected object of one tick, in the world frame.
struct Observation {
  Eigen::Vector2d center{0.0, 0.0};  ///< m
  double yaw = 0.0;                  ///< rad; front and back may be confused (taken modulo π)
  double length = 4.5;               ///< m
  double width = 1.8;                ///< m
  double score = 1.0;                ///< the detector's confidence, in [0, 1]
  /// An id the source gives the object (e.g. the true actor for perfect perception), or -1. The
  /// tracker never associates by it; it is carried to the track it updates, for diagnostics.
  int source_id = -1;
};

struct Track {
  int id = 0;                          ///< stable over the track's life, never reused
  Eigen::Vector2d position{0.0, 0.0};  ///< m, the filter's centre estimate
  Eigen::Vector2d velocity{0.0, 0.0};  ///< m/s
  Eigen::Matrix4d covariance = Eigen::Matrix4d::Zero();  ///< of [x, y, vx, vy]
  double yaw = 0.0;                                      ///< rad, in (-π, π]
  double length = 0.0;                                   ///< m
  double width = 0.0;                                    ///< m
  int hits = 0;            ///< observations it took, since birth (the birth counts)
  int misses = 0;          ///< consecutive ticks without one (coasting)
  bool confirmed = false;  ///< reached confirm_hits; stays confirmed until deleted
  int source_id = -1;      ///< of the last observation it took
};

struct TrackerConfig {
  double process_noise = 2.0;            ///< q, m²/s³: spectral density of the white acceleration
  double measurement_sigma = 0.3;        ///< m: σ of an observation's centre, per axis
  double initial_velocity_sigma = 10.0;  ///< m/s: σ of a new track's velocity (it starts at 0)
  /// On the squared Mahalanobis distance: χ²(2 dof)'s 99.99 % quantile. A true detection outside
  /// the gate is a miss and a duplicate birth, so the gate is wide; the optimal assignment, not
  /// the gate, keeps neighbours apart.
  double gate = 18.42;
  double min_birth_score = 0.3;  ///< an unmatched observation below it starts no track
  int confirm_hits = 3;          ///< hits that confirm a track
  int max_misses = 5;            ///< consecutive misses a confirmed track coasts through
  int max_tentative_misses = 1;  ///< the same before it is confirmed (clutter dies fast)
  /// m/s: a track slower than this, or whose speed is within 5 σ of zero, keeps its heading
  /// from the boxes alone.
  double moving_speed = 1.0;
  double yaw_smoothing = 0.3;   ///< in (0, 1]: weight of a new box's yaw (1 = take it as is)
  double size_smoothing = 0.2;  ///< in (0, 1]: the same for length and width

  /// @throws codiff::Error naming `source` and the offending field.
  void Validate(const std::string& source) const;
};

class Tracker {
 public:
  /// @throws codiff::Error on an invalid config.
  explicit Tracker(TrackerConfig config = {});

  /// One tick at time `t` (s, not before the previous tick's): predicts every track to t,
  /// associates, updates, ages, deletes and gives birth as the header says.
  /// @return every live track (tentative ones too), in order of birth.
  /// @throws codiff::Error if t is not finite or goes back, or an observation has a non-finite
  /// field, a non-positive size or a score outside [0, 1].
  const std::vector<Track>& Update(double t, const std::vector<Observation>& observations);

  const std::vector<Track>& tracks() const { return tracks_; }
  /// The confirmed tracks (what a planner should see), in order of birth.
  std::vector<Track> Confirmed() const;
  const TrackerConfig& config() const { return config_; }

 private:
  void Predict(double dt);
  // Kuhn–Munkres on the gated pairs: match[track] = observation index or -1.
  std::vector<int> Associate(const std::vector<Observation>& observations) const;
  void Correct(const Observation& observation, Track* track) const;
  void Birth(const Observation& observation);

  TrackerConfig config_;
  std::vector<Track> tracks_;
  int next_id_ = 1;
  double time_ = 0.0;
  bool started_ = false;
};

}  // namespace codiff::pipeline::drive
