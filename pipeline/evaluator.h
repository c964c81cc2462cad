#pragma once
// Average precision as the field computes it (OpenCOOD's eval_utils):
//   per frame, detections by descending score are matched greedily to the unmatched ground-truth
//   box of highest BEV IoU; IoU >= threshold is a true positive (the box is consumed), else a false
//   positive; every ground-truth box counts even in frames without detections;
//   AP = VOC all-point interpolation over the cumulative TP/FP curve.
// Sorting: "global" sorts all detections of all frames by score before accumulating (CoAlign,
// HEAL; the default here); "local" keeps OpenCOOD's default per-frame order. Always say which.

#include <cstdint>
#include <limits>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "pipeline/bev_box.h"

namespace codiff::pipeline {

struct ScoredBox {
  Box3d box;
  double score = 0.0;
};

struct GtBox {
  Box3d box;
  bool visible = true;  ///< counted only if visible
  std::string cls;      ///< actor class name ("car", "bus", ...); empty when unknown
  /// LiDAR points the ego's own sweep put on the object (a simulator knows them); -1 unknown.
  int ego_points = -1;
};

/// One evaluated frame: detections and ground truth in the same (ego) frame.
struct EvalFrame {
  std::string id;
  std::vector<ScoredBox> detections;
  std::vector<GtBox> ground_truth;
};

/// A rectangle of the bird's-eye view in the evaluated (ego) frame, m.
struct BevRange {
  double x_min = 0, y_min = 0, x_max = 0, y_max = 0;
  bool Contains(double x, double y) const {
    return x >= x_min && x <= x_max && y >= y_min && y <= y_max;
  }
};

struct EvalOptions {
  std::vector<double> iou_thresholds{0.3, 0.5, 0.7};
  std::string sorting = "global";  ///< global | local
  /// Boxes whose centre lies outside are dropped (both sides). None: no range filter.
  std::optional<BevRange> range;
  /// Distance buckets (m, by centre distance from the ego): AP is also reported per bucket.
  std::vector<double> distance_edges{0.0, 30.0, 50.0, 1e9};
  /// Occlusion buckets by GtBox::ego_points (how much of the object the ego sees itself; the
  /// first bucket, 0 points, holds what only its partners see): AP is also reported per bucket,
  /// named "ego:0", "ego:1-9", "ego:10+". Boxes of the other buckets are don't-care there
  /// (KITTI's way with difficulty levels: a detection on them counts neither way, since
  /// detections carry no occlusion); every other detection is a false positive. Reported only
  /// when some ground truth knows its ego_points.
  std::vector<int> ego_point_edges{0, 1, 10, std::numeric_limits<int>::max()};
  /// Ground truth that is not visible: "drop" it (OpenCOOD: a detection on it is a false
  /// positive) or "ignore" it (KITTI's don't-care: a detection that matches it at the threshold,
  /// and no visible box, counts neither way).
  std::string invisible = "drop";
};

struct ApRow {
  std::string bucket;  ///< "all", a distance bucket ("0-30", m) or an occlusion one ("ego:0")
  double iou = 0.0;
  /// None without ground truth (an empty range or bucket, every box invisible): with no box to
  /// find, precision and recall are undefined, and 0 would read as a detector that found nothing.
  std::optional<double> ap;
  std::int64_t ground_truth = 0;
  std::int64_t detections = 0;
  std::int64_t true_positives = 0;
};

struct EvalResult {
  EvalOptions options;
  std::int64_t frames = 0;
  std::vector<ApRow> rows;  ///< "all" first (one per threshold), then each bucket

  /// None where the row has no ground truth. @throws codiff::Error for a row that is not there.
  std::optional<double> Ap(double iou, const std::string& bucket = "all") const;
  std::string Table() const;
  std::string Csv() const;
  std::string Json() const;
};

/// @throws codiff::Error on bad options (unknown sorting, thresholds outside (0, 1)).
EvalResult Evaluate(const std::vector<EvalFrame>& frames, const EvalOptions& options = {});

/// An AP, or a difference of two APs, with its episode-bootstrap 95 % interval.
struct ApInterval {
  /// None without ground truth (for a difference: on either side); low and high are 0 then.
  std::optional<double> value;
  double low = 0.0, high = 0.0;  ///< 2.5 % and 97.5 % quantiles over the resamples
  int episodes = 0;
};

/// What tables print for an AP without ground truth.
inline constexpr const char* kNoGroundTruth = "no ground truth";

/// `ap` as printf's `format` ("%.3f") writes it, or "no ground truth".
std::string FormatAp(const std::optional<double>& ap, const char* format = "%.3f");

/// "0.512 [0.400, 0.600]": `ap` and the ends of `interval` (its bootstrap), or "no ground truth".
std::string FormatApWithInterval(const std::optional<double>& ap, const ApInterval& interval);

/// `ap` for JSON: the number, or null without ground truth.
nlohmann::ordered_json ApJson(const std::optional<double>& ap);

/// The episode of a frame: its id up to the last ':' ("21:340" -> "21"), or the whole id.
std::string EpisodeOf(const std::string& frame_id);

/// AP at `iou` over `frames` with a 95 % interval from resampling whole episodes with
/// replacement (frames of one episode are correlated; resampling frames would understate the
/// spread). With `baseline` (the same frame ids in the same order, e.g. another method on the
/// same simulation), the value is AP(frames) - AP(baseline), both from the same resampled
/// episodes. Seeded: the same inputs give the same interval. Without ground truth (on either
/// side) there is no value; a resample without any is left out of the interval.
/// @throws codiff::Error if the baseline's frames differ, or on bad options.
ApInterval BootstrapAp(const std::vector<EvalFrame>& frames, double iou,
                       const EvalOptions& options = {},
                       const std::vector<EvalFrame>* baseline = nullptr, int resamples = 2000,
                       std::uint64_t seed = 1);
/// The same over one bucket of Evaluate's rows (`bucket` as ApRow::bucket names it: "all",
/// "30-50", "ego:0"): e.g. a method minus late fusion on what only the ego's partners see, with
/// the interval paired by episode. No value when no frame's ground truth is in the bucket.
/// @throws codiff::Error for a bucket `options` does not define, naming the ones it does.
ApInterval BootstrapAp(const std::vector<EvalFrame>& frames, double iou, const std::string& bucket,
                       const EvalOptions& options = {},
                       const std::vector<EvalFrame>* baseline = nullptr, int resamples = 2000,
                       std::uint64_t seed = 1);

/// How precise the found boxes are: detections matched greedily by score to visible ground truth
/// at BEV IoU >= `iou` (as the evaluator matches, inside options.range).
struct BoxErrors {
  std::int64_t matched = 0;
  double median_heading_deg = 0.0;  ///< |heading error| over the full circle (a flip is 180°)
  double p90_heading_deg = 0.0;
  double flip_rate = 0.0;  ///< fraction of matches whose heading is off by more than 90°
  double median_centre_m = 0.0;
  double median_length_error_m = 0.0;  ///< |l_det - l_gt|
  /// Median of the signed centre offsets detection - truth per axis (m): near 0 for a detector
  /// in the evaluated frame; a frame mistake (boxes left in another frame, a height offset)
  /// shows as a bias that BEV IoU alone does not see in z.
  double median_offset_x_m = 0.0, median_offset_y_m = 0.0, median_offset_z_m = 0.0;
};
BoxErrors MeasureBoxErrors(const std::vector<EvalFrame>& frames, double iou = 0.5,
                           const EvalOptions& options = {});

/// Recall of each ground-truth class (GtBox::cls): the fraction of its visible boxes matched at
/// BEV IoU >= `iou` by a detection scoring >= `min_score`.
struct ClassRecall {
  std::string cls;
  std::int64_t ground_truth = 0;
  std::int64_t found = 0;
  double recall() const { return ground_truth > 0 ? static_cast<double>(found) / ground_truth : 0; }
};
std::vector<ClassRecall> RecallByClass(const std::vector<EvalFrame>& frames, double iou = 0.5,
                                       double min_score = 0.3, const EvalOptions& options = {});

/// BootstrapAp at each of options.iou_thresholds, in that order.
std::vector<ApInterval> BootstrapAps(const std::vector<EvalFrame>& frames,
                                     const EvalOptions& options = {},
                                     const std::vector<EvalFrame>* baseline = nullptr);

/// MeasureBoxErrors and RecallByClass results (taken at IoU 0.5, score >= 0.3) as a text table.
std::string BoxQualityTable(const BoxErrors& errors, const std::vector<ClassRecall>& recall);

/// The verdict on an AP difference: "better" / "worse" when its interval excludes 0, else "tie";
/// "untested (...)" without ground truth or with one episode.
const char* DifferenceVerdict(const ApInterval& difference);

/// An AP difference and its interval, signed, "+0.012 [+0.004, +0.020]": three decimals, more
/// (up to six) where the interval excludes 0 but its end nearer 0 would print as ±0.000, so
/// that a verdict of "better" or "worse" does not sit beside an interval that reads as
/// touching 0. "no ground truth" without a value.
std::string FormatDifference(const ApInterval& difference);

/// BootstrapAps results as a text table ("AP@0.5 0.871 95 % interval [0.842, 0.897] (3
/// episodes)"); for `difference` (against a baseline), whether the interval excludes 0.
std::string BootstrapTable(const std::vector<double>& ious,
                           const std::vector<ApInterval>& intervals, bool difference);

/// VOC2010 all-point interpolated AP of a precision/recall curve (both in detection order).
double VocAllPointAp(const std::vector<double>& recall, const std::vector<double>& precision);

/// Reads `codiff eval` input files (JSON; see README "Evaluation"): detections and ground truth
/// keyed by frame id, every frame of the ground truth (one the detections file does not list has
/// no detections, as one it lists with none). `listed`, when given, receives the ids the
/// detections file lists: a paired comparison keeps only frames both methods' files list.
/// @throws codiff::Error naming the file and field.
std::vector<EvalFrame> ReadEvalFiles(const std::string& detections_file,
                                     const std::string& ground_truth_file,
                                     std::set<std::string>* listed = nullptr);

/// The same from JSON text already in memory; the names stand for the files in messages.
/// @throws codiff::Error naming the file and field.
std::vector<EvalFrame> ParseEvalJson(const std::string& detections_json,
                                     const std::string& detections_file,
                                     const std::string& ground_truth_json,
                                     const std::string& ground_truth_file,
                                     std::set<std::string>* listed = nullptr);

}  // namespace codiff::pipeline
