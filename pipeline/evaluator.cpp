#include "pipeline/evaluator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>
#include <set>
#include <sstream>

#include "pipeline/statistics.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/random.h"

namespace codiff::pipeline {

namespace {

struct Outcome {
  double score;
  bool true_positive;
};

bool InRange(const Box3d& box, const std::optional<BevRange>& range) {
  return !range || range->Contains(box.center.x(), box.center.y());
}

double Distance(const Box3d& box) { return box.center.head<2>().norm(); }

// Which ground truth a row scores: a distance band [lo, hi) from the ego and, for an occlusion
// bucket, a band [points_lo, points_hi) of GtBox::ego_points (the rest visible: don't-care).
struct Bucket {
  std::string name = "all";
  double lo = 0.0, hi = 1e300;
  bool by_points = false;
  int points_lo = 0, points_hi = 0;
};

Bucket DistanceBucket(double lo, double hi) {
  char name[32];
  if (hi >= 1e8) {
    std::snprintf(name, sizeof(name), "%g+", lo);
  } else {
    std::snprintf(name, sizeof(name), "%g-%g", lo, hi);
  }
  return {name, lo, hi};
}

Bucket PointsBucket(int lo, int hi) {
  char name[40];
  if (hi == std::numeric_limits<int>::max()) {
    std::snprintf(name, sizeof(name), "ego:%d+", lo);
  } else if (hi == lo + 1) {
    std::snprintf(name, sizeof(name), "ego:%d", lo);
  } else {
    std::snprintf(name, sizeof(name), "ego:%d-%d", lo, hi - 1);
  }
  Bucket b{name};
  b.by_points = true, b.points_lo = lo, b.points_hi = hi;
  return b;
}

// The buckets Evaluate scores, in its order: all, each distance bucket, then (with `points`)
// each bucket of ego points.
std::vector<Bucket> BucketsOf(const EvalOptions& options, bool points) {
  std::vector<Bucket> buckets{Bucket{}};
  const std::vector<double>& d = options.distance_edges;
  for (std::size_t b = 0; b + 1 < d.size(); ++b) buckets.push_back(DistanceBucket(d[b], d[b + 1]));
  const std::vector<int>& p = options.ego_point_edges;
  for (std::size_t b = 0; points && b + 1 < p.size(); ++b) {
    buckets.push_back(PointsBucket(p[b], p[b + 1]));
  }
  return buckets;
}

// Greedy matching of one frame at one threshold; appends outcomes, returns the GT count. With
// `pairs`, also appends each true positive as (detection index, ground-truth index) in `frame`.
std::int64_t MatchFrame(const EvalFrame& frame, double threshold, const EvalOptions& options,
                        const Bucket& bucket, std::vector<Outcome>* outcomes,
                        std::vector<std::pair<std::size_t, std::size_t>>* pairs = nullptr) {
  std::vector<std::size_t> gt;
  std::vector<const Box3d*> dont_care;
  for (std::size_t i = 0; i < frame.ground_truth.size(); ++i) {
    const GtBox& g = frame.ground_truth[i];
    const double d = Distance(g.box);
    if (!InRange(g.box, options.range) || d < bucket.lo || d >= bucket.hi) continue;
    const bool in_bucket =
        !bucket.by_points || (g.ego_points >= bucket.points_lo && g.ego_points < bucket.points_hi);
    if (g.visible && in_bucket) {
      gt.push_back(i);
    } else if (g.visible || options.invisible == "ignore") {
      dont_care.push_back(&g.box);
    }
  }
  std::vector<std::size_t> dets;
  for (std::size_t i = 0; i < frame.detections.size(); ++i) {
    const Box3d& box = frame.detections[i].box;
    const double dist = Distance(box);
    if (InRange(box, options.range) && dist >= bucket.lo && dist < bucket.hi) dets.push_back(i);
  }
  std::stable_sort(dets.begin(), dets.end(), [&frame](std::size_t a, std::size_t b) {
    return frame.detections[a].score > frame.detections[b].score;
  });
  const std::int64_t count = static_cast<std::int64_t>(gt.size());
  for (const std::size_t d : dets) {
    const ScoredBox& det = frame.detections[d];
    double best = -1.0;
    std::size_t best_index = 0;
    for (std::size_t i = 0; i < gt.size(); ++i) {
      const double iou = BevIou(det.box, frame.ground_truth[gt[i]].box);
      if (iou > best) {
        best = iou;
        best_index = i;
      }
    }
    const bool tp = !gt.empty() && best >= threshold;
    if (tp) {
      if (pairs != nullptr) pairs->emplace_back(d, gt[best_index]);
      gt.erase(gt.begin() + static_cast<std::ptrdiff_t>(best_index));
    }
    if (!tp && std::any_of(dont_care.begin(), dont_care.end(),
                           [&](const Box3d* g) { return BevIou(det.box, *g) >= threshold; })) {
      continue;  // on a don't-care box: neither a true nor a false positive
    }
    outcomes->push_back({det.score, tp});
  }
  return count;
}

// AP of the outcomes of all frames (in frame order) against `total_gt` boxes.
ApRow ScoreOutcomes(std::vector<Outcome> outcomes, std::int64_t total_gt,
                    const EvalOptions& options) {
  if (options.sorting == "global") {
    std::stable_sort(outcomes.begin(), outcomes.end(),
                     [](const Outcome& a, const Outcome& b) { return a.score > b.score; });
  }
  std::vector<double> recall, precision;
  std::int64_t tp = 0, fp = 0;
  for (const Outcome& o : outcomes) {
    (o.true_positive ? tp : fp) += 1;
    recall.push_back(total_gt > 0 ? static_cast<double>(tp) / total_gt : 0.0);
    precision.push_back(static_cast<double>(tp) / (tp + fp));
  }
  ApRow row;
  if (total_gt > 0) row.ap = VocAllPointAp(recall, precision);
  row.ground_truth = total_gt;
  row.detections = static_cast<std::int64_t>(outcomes.size());
  row.true_positives = tp;
  return row;
}

ApRow Score(const std::vector<EvalFrame>& frames, double threshold, const EvalOptions& options,
            const Bucket& bucket) {
  std::vector<Outcome> outcomes;
  std::int64_t total_gt = 0;
  for (const EvalFrame& frame : frames) {
    total_gt += MatchFrame(frame, threshold, options, bucket, &outcomes);
  }
  ApRow row = ScoreOutcomes(std::move(outcomes), total_gt, options);
  row.bucket = bucket.name;
  row.iou = threshold;
  return row;
}

// The evaluator's true positives of one frame at `iou` (every distance), as (detection index,
// ground-truth index) pairs.
std::vector<std::pair<std::size_t, std::size_t>> MatchPairs(const EvalFrame& frame, double iou,
                                                            const EvalOptions& options) {
  std::vector<Outcome> outcomes;
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  MatchFrame(frame, iou, options, Bucket{}, &outcomes, &pairs);
  return pairs;
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * (v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(pos);
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

}  // namespace

double VocAllPointAp(const std::vector<double>& recall, const std::vector<double>& precision) {
  std::vector<double> mrec{0.0}, mpre{0.0};
  mrec.insert(mrec.end(), recall.begin(), recall.end());
  mpre.insert(mpre.end(), precision.begin(), precision.end());
  mrec.push_back(1.0);
  mpre.push_back(0.0);
  for (std::size_t i = mpre.size() - 1; i-- > 0;) mpre[i] = std::max(mpre[i], mpre[i + 1]);
  double ap = 0.0;
  for (std::size_t i = 1; i < mrec.size(); ++i) {
    if (mrec[i] != mrec[i - 1]) ap += (mrec[i] - mrec[i - 1]) * mpre[i];
  }
  return ap;
}

EvalResult Evaluate(const std::vector<EvalFrame>& frames, const EvalOptions& options) {
  if (options.sorting != "global" && options.sorting != "local") {
    throw MakeError("evaluation sorting: expected global | local, got '", options.sorting, "'");
  }
  for (const double t : options.iou_thresholds) {
    if (!(t > 0 && t < 1)) throw MakeError("evaluation IoU threshold ", t, " is not in (0, 1)");
  }
  if (options.invisible != "drop" && options.invisible != "ignore") {
    throw MakeError("evaluation invisible: expected drop | ignore, got '", options.invisible, "'");
  }
  if (const std::optional<BevRange>& r = options.range) {
    if (!(std::isfinite(r->x_min) && std::isfinite(r->x_max) && std::isfinite(r->y_min) &&
          std::isfinite(r->y_max) && r->x_min < r->x_max && r->y_min < r->y_max)) {
      throw Error(
          "evaluation range: expected finite [x_min, y_min, x_max, y_max] with x_min < "
          "x_max and y_min < y_max");
    }
  }
  const std::vector<int>& points = options.ego_point_edges;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (points[i] < 0 || (i > 0 && points[i] <= points[i - 1])) {
      throw Error("evaluation ego_point_edges: expected increasing point counts >= 0");
    }
  }
  EvalResult result;
  result.options = options;
  result.frames = static_cast<std::int64_t>(frames.size());
  const bool points_known = std::any_of(frames.begin(), frames.end(), [](const EvalFrame& f) {
    return std::any_of(f.ground_truth.begin(), f.ground_truth.end(),
                       [](const GtBox& g) { return g.ego_points >= 0; });
  });
  for (const Bucket& bucket : BucketsOf(options, points_known)) {
    for (const double t : options.iou_thresholds) {
      result.rows.push_back(Score(frames, t, options, bucket));
    }
  }
  return result;
}

std::string FormatAp(const std::optional<double>& ap, const char* format) {
  if (!ap) return kNoGroundTruth;
  char text[32];
  std::snprintf(text, sizeof(text), format, *ap);
  return text;
}

std::string FormatApWithInterval(const std::optional<double>& ap, const ApInterval& interval) {
  if (!ap) return kNoGroundTruth;
  char text[64];
  std::snprintf(text, sizeof(text), "%.3f [%.3f, %.3f]", *ap, interval.low, interval.high);
  return text;
}

nlohmann::ordered_json ApJson(const std::optional<double>& ap) {
  return ap ? nlohmann::ordered_json(*ap) : nlohmann::ordered_json(nullptr);
}

std::optional<double> EvalResult::Ap(double iou, const std::string& bucket) const {
  for (const ApRow& row : rows) {
    if (row.bucket == bucket && std::fabs(row.iou - iou) < 1e-9) return row.ap;
  }
  throw MakeError("no AP row for IoU ", iou, " in bucket '", bucket, "'");
}

std::string EvalResult::Table() const {
  std::ostringstream out;
  char line[160];
  std::snprintf(line, sizeof(line),
                "AP (BEV IoU, VOC all-point, %s sorting, invisible GT %s) over %lld frames\n",
                options.sorting.c_str(), options.invisible == "ignore" ? "ignored" : "dropped",
                static_cast<long long>(frames));
  out << line;
  // The AP column is as wide as "no ground truth".
  std::snprintf(line, sizeof(line), "%-10s %6s %15s %8s %8s %8s\n", "bucket", "IoU", "AP", "GT",
                "dets", "TP");
  out << line;
  for (const ApRow& r : rows) {
    std::snprintf(line, sizeof(line), "%-10s %6.2f %15s %8lld %8lld %8lld\n", r.bucket.c_str(),
                  r.iou, FormatAp(r.ap, "%.4f").c_str(), static_cast<long long>(r.ground_truth),
                  static_cast<long long>(r.detections), static_cast<long long>(r.true_positives));
    out << line;
  }
  return out.str();
}

std::string EvalResult::Csv() const {
  std::ostringstream out;
  out << "bucket,iou,ap,ground_truth,detections,true_positives,sorting\n";
  for (const ApRow& r : rows) {
    out << r.bucket << ',' << r.iou << ',';
    if (r.ap) out << *r.ap;  // empty without ground truth (ground_truth 0 says why)
    out << ',' << r.ground_truth << ',' << r.detections << ',' << r.true_positives << ','
        << options.sorting << '\n';
  }
  return out.str();
}

std::string EvalResult::Json() const {
  nlohmann::ordered_json rows_json = nlohmann::ordered_json::array();
  for (const ApRow& r : rows) {
    rows_json.push_back({{"bucket", r.bucket},
                         {"iou", r.iou},
                         {"ap", ApJson(r.ap)},
                         {"ground_truth", r.ground_truth},
                         {"detections", r.detections},
                         {"true_positives", r.true_positives}});
  }
  nlohmann::ordered_json json = {
      {"protocol", "BEV rotated IoU, greedy matching per frame, VOC2010 all-point AP"},
      {"sorting", options.sorting},
      {"invisible", options.invisible},
      {"iou_thresholds", options.iou_thresholds},
      {"range", options.range ? std::vector<double>{options.range->x_min, options.range->y_min,
                                                    options.range->x_max, options.range->y_max}
                              : std::vector<double>{}},
      {"distance_edges", options.distance_edges},
      {"ego_point_edges", options.ego_point_edges},
      {"frames", frames},
      {"rows", std::move(rows_json)}};
  return json.dump(1) + "\n";
}

std::string EpisodeOf(const std::string& frame_id) {
  const std::size_t colon = frame_id.rfind(':');
  return colon == std::string::npos ? frame_id : frame_id.substr(0, colon);
}

namespace {

// The matched outcomes and ground-truth count of one episode, of the frames (side 0) and of the
// baseline (side 1). Matching does not depend on the resample: each frame is matched once.
struct EpisodeOutcomes {
  std::vector<Outcome> outcomes[2];
  std::int64_t ground_truth[2] = {0, 0};
};

// The bucket Evaluate names `name` under `options`.
Bucket BucketNamed(const std::string& name, const EvalOptions& options) {
  std::string names;
  for (const Bucket& b : BucketsOf(options, true)) {
    if (b.name == name) return b;
    names += (names.empty() ? "" : " | ") + b.name;
  }
  throw MakeError("bootstrap: no bucket '", name, "' (expected ", names, ")");
}

std::vector<EpisodeOutcomes> MatchEpisodes(const std::vector<EvalFrame>& frames, double iou,
                                           const EvalOptions& options, const Bucket& bucket,
                                           const std::vector<EvalFrame>* baseline) {
  std::vector<EpisodeOutcomes> episodes;
  std::map<std::string, std::size_t> index;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const auto [it, added] = index.emplace(EpisodeOf(frames[f].id), episodes.size());
    if (added) episodes.emplace_back();
    EpisodeOutcomes& e = episodes[it->second];
    e.ground_truth[0] += MatchFrame(frames[f], iou, options, bucket, &e.outcomes[0]);
    if (baseline != nullptr) {
      e.ground_truth[1] += MatchFrame((*baseline)[f], iou, options, bucket, &e.outcomes[1]);
    }
  }
  return episodes;
}

}  // namespace

ApInterval BootstrapAp(const std::vector<EvalFrame>& frames, double iou, const EvalOptions& options,
                       const std::vector<EvalFrame>* baseline, int resamples, std::uint64_t seed) {
  return BootstrapAp(frames, iou, "all", options, baseline, resamples, seed);
}

ApInterval BootstrapAp(const std::vector<EvalFrame>& frames, double iou, const std::string& bucket,
                       const EvalOptions& options, const std::vector<EvalFrame>* baseline,
                       int resamples, std::uint64_t seed) {
  Evaluate({}, options);  // validates the options
  const Bucket scored = BucketNamed(bucket, options);
  if (baseline != nullptr) {
    bool same = baseline->size() == frames.size();
    for (std::size_t i = 0; same && i < frames.size(); ++i)
      same = (*baseline)[i].id == frames[i].id;
    if (!same)
      throw MakeError("bootstrap: the baseline must hold the same frames in the same order");
  }
  const std::vector<EpisodeOutcomes> episodes =
      MatchEpisodes(frames, iou, options, scored, baseline);
  // AP of side `which` over the picked episodes; none without ground truth.
  auto ap_of = [&](const std::vector<std::size_t>& pick, int which) {
    std::vector<Outcome> outcomes;
    std::int64_t gt = 0;
    for (const std::size_t e : pick) {
      outcomes.insert(outcomes.end(), episodes[e].outcomes[which].begin(),
                      episodes[e].outcomes[which].end());
      gt += episodes[e].ground_truth[which];
    }
    return ScoreOutcomes(std::move(outcomes), gt, options).ap;
  };
  auto value_of = [&](const std::vector<std::size_t>& pick) -> std::optional<double> {
    const std::optional<double> ap = ap_of(pick, 0);
    if (baseline == nullptr || !ap) return ap;
    const std::optional<double> base = ap_of(pick, 1);
    if (!base) return std::nullopt;
    return *ap - *base;
  };
  ApInterval out;
  out.episodes = static_cast<int>(episodes.size());
  std::vector<std::size_t> all(episodes.size());
  std::iota(all.begin(), all.end(), std::size_t{0});
  out.value = value_of(all);
  if (!out.value) return out;
  Rng rng(seed);
  std::vector<double> values;
  std::vector<std::size_t> pick(episodes.size());
  for (int r = 0; r < resamples; ++r) {
    for (std::size_t& e : pick) e = rng.Below(episodes.size());
    // A resample of episodes without ground truth has no AP: it is left out, not scored 0.
    if (const std::optional<double> v = value_of(pick)) values.push_back(*v);
  }
  out.low = Quantile(values, 0.025);
  out.high = Quantile(values, 0.975);
  return out;
}

BoxErrors MeasureBoxErrors(const std::vector<EvalFrame>& frames, double iou,
                           const EvalOptions& options) {
  std::vector<double> heading, centre, length, offset[3];
  std::int64_t flips = 0;
  for (const EvalFrame& frame : frames) {
    for (const auto& [d, g] : MatchPairs(frame, iou, options)) {
      const Box3d& a = frame.detections[d].box;
      const Box3d& b = frame.ground_truth[g].box;
      const double error = std::abs(std::remainder(a.yaw - b.yaw, 2 * M_PI)) * 180.0 / M_PI;
      heading.push_back(error);
      flips += error > 90.0;
      centre.push_back((a.center - b.center).head<2>().norm());
      length.push_back(std::abs(a.size.x() - b.size.x()));
      for (int k = 0; k < 3; ++k) offset[k].push_back(a.center[k] - b.center[k]);
    }
  }
  BoxErrors e;
  e.matched = static_cast<std::int64_t>(heading.size());
  if (e.matched == 0) return e;
  e.median_heading_deg = Quantile(heading, 0.5);
  e.p90_heading_deg = Quantile(heading, 0.9);
  e.flip_rate = static_cast<double>(flips) / e.matched;
  e.median_centre_m = Quantile(centre, 0.5);
  e.median_length_error_m = Quantile(length, 0.5);
  e.median_offset_x_m = Quantile(offset[0], 0.5);
  e.median_offset_y_m = Quantile(offset[1], 0.5);
  e.median_offset_z_m = Quantile(offset[2], 0.5);
  return e;
}

std::vector<ClassRecall> RecallByClass(const std::vector<EvalFrame>& frames, double iou,
                                       double min_score, const EvalOptions& options) {
  std::map<std::string, ClassRecall> by_class;
  for (const EvalFrame& frame : frames) {
    for (const GtBox& g : frame.ground_truth) {
      if (!g.visible || !InRange(g.box, options.range)) continue;
      ClassRecall& r = by_class[g.cls.empty() ? "unknown" : g.cls];
      r.cls = g.cls.empty() ? "unknown" : g.cls;
      ++r.ground_truth;
    }
    EvalFrame confident{frame.id, {}, frame.ground_truth};
    for (const ScoredBox& d : frame.detections) {
      if (d.score >= min_score) confident.detections.push_back(d);
    }
    for (const auto& [d, g] : MatchPairs(confident, iou, options)) {
      const std::string& cls = frame.ground_truth[g].cls;
      ++by_class[cls.empty() ? "unknown" : cls].found;
    }
  }
  std::vector<ClassRecall> out;
  for (auto& [name, r] : by_class) out.push_back(r);
  return out;
}

std::vector<ApInterval> BootstrapAps(const std::vector<EvalFrame>& frames,
                                     const EvalOptions& options,
                                     const std::vector<EvalFrame>* baseline) {
  std::vector<ApInterval> intervals;
  for (const double iou : options.iou_thresholds) {
    intervals.push_back(BootstrapAp(frames, iou, options, baseline));
  }
  return intervals;
}

std::string BoxQualityTable(const BoxErrors& e, const std::vector<ClassRecall>& recall) {
  std::ostringstream out;
  char line[200];
  std::snprintf(line, sizeof(line),
                "boxes matched at IoU >= 0.5: %lld; heading error median %.2f deg, p90 %.2f deg, "
                "flips (> 90 deg) %.2f %%; centre error median %.3f m; length error median "
                "%.3f m\n",
                static_cast<long long>(e.matched), e.median_heading_deg, e.p90_heading_deg,
                100.0 * e.flip_rate, e.median_centre_m, e.median_length_error_m);
  out << line << "recall at IoU 0.5, score >= 0.3, by class:\n";
  for (const ClassRecall& r : recall) {
    std::snprintf(line, sizeof(line), "  %-11s %6lld of %6lld  %.3f\n", r.cls.c_str(),
                  static_cast<long long>(r.found), static_cast<long long>(r.ground_truth),
                  r.recall());
    out << line;
  }
  return out.str();
}

const char* DifferenceVerdict(const ApInterval& difference) {
  if (!difference.value) return "untested (no ground truth)";
  // One episode resamples to itself: [x, x] would read as a decided difference.
  if (!HasInterval(difference.episodes)) return "untested (an interval needs >= 2 episodes)";
  return difference.low > 0 ? "better" : difference.high < 0 ? "worse" : "tie";
}

std::string FormatDifference(const ApInterval& difference) {
  if (!difference.value) return kNoGroundTruth;
  char text[96];
  if (!HasInterval(difference.episodes)) {
    std::snprintf(text, sizeof(text), "%+.3f [no interval]", *difference.value);
    return text;
  }
  // The end nearer 0, where an interval that excludes 0 would read as touching it.
  const double near = std::min(std::abs(difference.low), std::abs(difference.high));
  const bool excludes_zero = difference.low > 0 || difference.high < 0;
  int digits = 3;
  while (excludes_zero && digits < 6 && near < 0.5 * std::pow(10.0, -digits)) ++digits;
  std::snprintf(text, sizeof(text), "%+.*f [%+.*f, %+.*f]", digits, *difference.value, digits,
                difference.low, digits, difference.high);
  return text;
}

std::string BootstrapTable(const std::vector<double>& ious,
                           const std::vector<ApInterval>& intervals, bool difference) {
  std::ostringstream out;
  char line[200];
  for (std::size_t k = 0; k < ious.size() && k < intervals.size(); ++k) {
    const double iou = ious[k];
    const ApInterval& i = intervals[k];
    if (!difference && !i.value) {
      std::snprintf(line, sizeof(line), "AP@%.1f %s (%d episodes)\n", iou, kNoGroundTruth,
                    i.episodes);
    } else if (!difference && !HasInterval(i.episodes)) {
      std::snprintf(line, sizeof(line),
                    "AP@%.1f %.3f  (%d episode: an interval needs >= 2 episodes)\n", iou, *i.value,
                    i.episodes);
    } else if (!difference) {
      std::snprintf(line, sizeof(line), "AP@%.1f %.3f  95 %% interval [%.3f, %.3f] (%d episodes)\n",
                    iou, *i.value, i.low, i.high, i.episodes);
    } else {
      std::snprintf(line, sizeof(line),
                    "AP@%.1f minus baseline, 95 %% interval: %s (%d episodes): %s\n", iou,
                    FormatDifference(i).c_str(), i.episodes, DifferenceVerdict(i));
    }
    out << line;
  }
  return out.str();
}

namespace {

Box3d BoxFrom(const nlohmann::json& j, const std::string& where) {
  Box3d box;
  const auto center = j.at("center").get<std::vector<double>>();
  const auto size = j.at("size").get<std::vector<double>>();
  if (center.size() != 3 || size.size() != 3) {
    throw MakeError(where, ": 'center' and 'size' need 3 numbers each");
  }
  box.center = {center[0], center[1], center[2]};
  box.size = {size[0], size[1], size[2]};
  box.yaw = j.at("yaw").get<double>();
  if (!box.center.allFinite() || !box.size.allFinite() || !std::isfinite(box.yaw) ||
      (box.size.array() < 0).any()) {
    throw MakeError(where, ": a box needs finite values and non-negative sizes");
  }
  return box;
}

nlohmann::json Parse(const std::string& text, const std::string& name) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw MakeError(name, ": malformed JSON: ", e.what());
  }
}

// A ground-truth box of frame `where`: its box, visibility, class and ego points when given.
GtBox GtBoxFrom(const nlohmann::json& b, const std::string& where) {
  GtBox box{BoxFrom(b, where), b.value("visible", true), {}};
  if (b.contains("class")) box.cls = b.at("class").get<std::string>();
  if (b.contains("ego_points")) {
    const nlohmann::json& n = b.at("ego_points");
    if (!n.is_number_integer() || n.get<long long>() < 0 ||
        n.get<long long>() > std::numeric_limits<int>::max()) {
      throw MakeError(where, ": 'ego_points' must be a whole number of points >= 0");
    }
    box.ego_points = n.get<int>();
  }
  return box;
}

// The ground truth's frames, each at `index`[its id].
std::vector<EvalFrame> ReadGroundTruth(const nlohmann::json& gt,
                                       const std::string& ground_truth_file,
                                       std::map<std::string, std::size_t>* index) {
  std::vector<EvalFrame> frames;
  try {
    for (const auto& f : gt.at("frames")) {
      EvalFrame frame;
      frame.id = f.at("id").get<std::string>();
      const std::string where = ground_truth_file + ": frame '" + frame.id + "'";
      for (const auto& b : f.at("boxes")) frame.ground_truth.push_back(GtBoxFrom(b, where));
      if (!index->emplace(frame.id, frames.size()).second) {
        throw MakeError(ground_truth_file, ": frame '", frame.id, "' appears twice");
      }
      frames.push_back(std::move(frame));
    }
  } catch (const nlohmann::json::exception& e) {
    throw MakeError(ground_truth_file,
                    ": expected {\"frames\": [{\"id\", \"boxes\": [{\"center\", "
                    "\"size\", \"yaw\", \"visible\", \"class\", \"ego_points\"}]}]}: ",
                    e.what());
  }
  return frames;
}

// Adds the detections to the ground truth's frames of the same id.
void ReadDetections(const nlohmann::json& det, const std::string& detections_file,
                    const std::string& ground_truth_file,
                    const std::map<std::string, std::size_t>& index, std::vector<EvalFrame>* frames,
                    std::set<std::string>* listed) {
  std::set<std::string> seen;
  try {
    for (const auto& f : det.at("frames")) {
      const std::string id = f.at("id").get<std::string>();
      const auto it = index.find(id);
      if (it == index.end()) {
        throw MakeError(detections_file, ": frame '", id, "' is not in ", ground_truth_file);
      }
      if (!seen.insert(id).second) {
        throw MakeError(detections_file, ": frame '", id, "' appears twice");
      }
      const std::string where = detections_file + ": frame '" + id + "'";
      for (const auto& b : f.at("boxes")) {
        const double score = b.at("score").get<double>();
        if (!std::isfinite(score)) throw MakeError(where, ": a score must be finite");
        (*frames)[it->second].detections.push_back({BoxFrom(b, where), score});
      }
    }
  } catch (const nlohmann::json::exception& e) {
    throw MakeError(detections_file,
                    ": expected {\"frames\": [{\"id\", \"boxes\": [{\"center\", "
                    "\"size\", \"yaw\", \"score\"}]}]}: ",
                    e.what());
  }
  if (listed != nullptr) *listed = std::move(seen);
}

}  // namespace

std::vector<EvalFrame> ReadEvalFiles(const std::string& detections_file,
                                     const std::string& ground_truth_file,
                                     std::set<std::string>* listed) {
  return ParseEvalJson(ReadFileOrThrow(detections_file), detections_file,
                       ReadFileOrThrow(ground_truth_file), ground_truth_file, listed);
}

std::vector<EvalFrame> ParseEvalJson(const std::string& detections_json,
                                     const std::string& detections_file,
                                     const std::string& ground_truth_json,
                                     const std::string& ground_truth_file,
                                     std::set<std::string>* listed) {
  const nlohmann::json gt = Parse(ground_truth_json, ground_truth_file);
  const nlohmann::json det = Parse(detections_json, detections_file);
  std::map<std::string, std::size_t> index;
  std::vector<EvalFrame> frames = ReadGroundTruth(gt, ground_truth_file, &index);
  ReadDetections(det, detections_file, ground_truth_file, index, &frames, listed);
  return frames;
}

}  // namespace codiff::pipeline
