#pragma once
// The calibration report (`codiff calib-bench`): how well each aligner recovers the true
// relative poses, with numbers no real dataset can give — the true pose and the true identity of
// every box are known. Per frame and noise level, every agent sends boxes in its own LiDAR frame,
// either ground truth jittered like a detector or the detector's own, with its noisy pose; the
// ego (agent 0) calibrates with each aligner. With a delay of k frames the senders' boxes and
// poses are those of tick t − k while the ego's are of t, and the truth is the relative pose of
// the ego at t and the sender at t − k: vehicles that moved in between are where the sender saw
// them, not where the ego does.

#include <deque>
#include <map>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/detector/detector.h"
#include "pipeline/frames.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

struct CalibrationStudyConfig {
  std::vector<double> sigmas{0.2, 0.4, 0.6, 0.8, 1.0};  ///< σt m = σr deg, Gaussian, per frame
  std::vector<calib::AlignerKind> aligners{calib::AlignerKind::kNone, calib::AlignerKind::kPcm,
                                           calib::AlignerKind::kCoAlign, calib::AlignerKind::kRoCo};
  double jitter_m = 0.15;   ///< "gt" boxes: centre noise per axis (1 σ)
  double jitter_deg = 1.5;  ///< "gt" boxes: heading noise (1 σ)
  int min_points = 5;       ///< a box is sent when the sender has this many points on it
  double truth_iou = 0.3;   ///< detector boxes take the identity of the GT box they overlap
  std::int64_t seed = 17;
  int delay_frames = 0;  ///< the senders' messages are of tick t - delay_frames
  /// With a delay: "capture" calibrates against the ego's boxes of t - k and carries the result
  /// by the ego's odometry (calib::CarryToNow), "arrival" against the ego's boxes of t.
  calib::CalibrateAt calibrate_at = calib::CalibrateAt::kCapture;
  calib::CalibrationConfig calibration;
};

struct CalibrationRow {
  std::string scenario, boxes, aligner;  ///< boxes: "gt-jitter" | "detector"
  double sigma = 0;
  std::int64_t senders = 0;
  double before_median_m = 0, before_p95_m = 0, after_median_m = 0, after_p95_m = 0;
  double before_median_deg = 0, before_p95_deg = 0, after_median_deg = 0, after_p95_deg = 0;
  double worse_fraction = 0;         ///< senders whose error grew (translation)
  double precision = 0, recall = 0;  ///< of the matches, against the true identities
  double fallback_rate = 0;
  /// Over the senders that sent >= 3 of the vehicles the ego sent (true identities): those
  /// a calibration from shared objects can be asked to handle.
  std::int64_t senders_sharing_3 = 0;
  double fallback_rate_sharing_3 = 0;
  double milliseconds = 0;  ///< per Calibrate() call (one ego-frame)
  double co_visible = 0;    ///< mean objects both the ego and the sender sent
};

class CalibrationStudy {
 public:
  /// `detector` may be null: then only "gt-jitter" boxes are studied.
  CalibrationStudy(const CalibrationStudyConfig& config, const Detector* detector);
  /// Frames in tick order, one scenario run after another; a history-only frame
  /// (CooperativeFrame::history_only) is kept for later delayed messages and not studied, and so
  /// is a frame whose senders' delayed data is not there yet.
  void Process(const std::string& scenario, const CooperativeFrame& frame);
  std::vector<CalibrationRow> Rows() const;
  static std::string Table(const std::vector<CalibrationRow>& rows);
  static std::string Json(const std::vector<CalibrationRow>& rows, const std::string& note);

 private:
  struct Accumulator {
    std::vector<double> before_m, before_deg, after_m, after_deg;
    std::int64_t worse = 0, fallbacks = 0, senders = 0, calls = 0;
    std::int64_t senders_sharing_3 = 0, fallbacks_sharing_3 = 0;
    std::int64_t matches = 0, correct = 0, co_visible = 0;
    double milliseconds = 0;
  };
  using Key = std::tuple<std::string, std::string, double, std::string>;
  /// What one agent sends at one tick.
  struct Sent {
    int agent = 0;
    std::int64_t tick = 0;
    sim::PlanarPose lidar;                        ///< true
    std::vector<calib::BoxMeasurement> boxes[2];  ///< gt-jitter, detector
  };
  std::vector<Sent> SentAt(const CooperativeFrame& frame) const;
  /// sent[0]: the ego now; `ego_then`: the ego at the senders' capture tick (calibrate_at
  /// "capture" with a delay), else null.
  void Study(const std::string& scenario, int kind, const std::vector<const Sent*>& sent,
             const Sent* ego_then);

  CalibrationStudyConfig config_;
  const Detector* detector_;
  std::map<std::string, std::unique_ptr<calib::Aligner>> aligners_;
  std::map<Key, Accumulator> cells_;
  std::string scenario_;  ///< of the frames in past_
  /// (tick, what every agent sent) of the last delay_frames + 1 ticks, oldest first.
  std::deque<std::pair<std::int64_t, std::vector<Sent>>> past_;
};

}  // namespace codiff::pipeline
