#pragma once
// The online cooperative pipeline, one tick at a time (issue: SUMO -> LiDAR -> detector per agent
// -> channel -> aligner -> fusion -> evaluator, no disk):
//
//   CooperativeRunner runner(detector, scenario, config);
//   while (auto frame = source.Next()) runner.Process(std::move(*frame));
//   CooperativeReport report = runner.Report();   // AP per method x aligner x noise level
//
// Each tick every agent detects once on its own sweep; then, for each noise level, the ego
// receives the others' messages through the channel (pose noise, delay, loss, range), calibrates
// their poses with each aligner and fuses with each method. Ground truth is at the current tick,
// in the ego's true LiDAR frame, inside the detector's grid.

#include <map>
#include <memory>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/detector/detector.h"
#include "pipeline/evaluator.h"
#include "pipeline/frames.h"
#include "pipeline/messages.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

struct CooperativeConfig {
  std::vector<std::string> methods{"none", "late", "early"};  ///< none | late | early
  std::vector<std::string> aligners{"none", "pcm"};           ///< none | pcm | coalign | roco
  std::vector<double> noise_levels{0.0, 0.2,
                                   0.4};  ///< σt (m) = σr (degrees), as the paper's tables
  int ego = 0;                            ///< agent id of the ego
  int early_max_pillars = 48000;          ///< pillar cap of early fusion's union
  calib::CalibrationConfig calibration;
  /// @throws codiff::Error naming the field.
  void Validate(const std::string& source) const;
};

/// Relative-pose errors of the delivered senders, before and after calibration.
struct PoseErrors {
  std::vector<double> before_m, before_deg, after_m, after_deg;
  std::int64_t fallbacks = 0, senders = 0;
  double milliseconds = 0.0;  ///< Calibrate() time, summed
  std::int64_t calls = 0;
  std::map<std::string, int> reasons;  ///< fallbacks by calib::FallbackName
};

struct CooperativeRow {
  std::string method, aligner;
  double noise = 0.0;
  double ap30 = 0, ap50 = 0, ap70 = 0;
  std::int64_t ground_truth = 0;
  double median_before_m = 0, median_after_m = 0, median_before_deg = 0, median_after_deg = 0;
  double fallback_rate = 0, calibrate_ms = 0;
  std::map<std::string, int> fallback_reasons;
};

struct CooperativeReport {
  std::string source;  ///< scenario, seed, channel: printed beside the numbers
  std::int64_t frames = 0;
  std::vector<CooperativeRow> rows;
  std::string Table() const;
  std::string Json() const;
};

class CooperativeRunner {
 public:
  CooperativeRunner(const Detector& detector, const sim::Scenario& scenario,
                    const CooperativeConfig& config);
  void Process(CooperativeFrame frame);
  CooperativeReport Report(const std::string& source) const;

 private:
  using CellKey = std::tuple<std::string, std::string, double>;  // method, aligner, noise
  void EvaluateLevel(double noise, std::size_t ego_index, const std::vector<GtBox>& truth);

  const Detector& detector_;
  sim::Scenario scenario_;
  CooperativeConfig config_;
  std::map<std::string, std::unique_ptr<calib::Aligner>> aligners_;
  FrameHistory history_;
  std::map<std::int64_t, std::map<int, std::vector<Detection>>> detections_;  ///< tick -> agent
  std::map<CellKey, std::vector<EvalFrame>> cells_;
  std::map<std::pair<std::string, double>, PoseErrors> pose_errors_;  ///< (aligner, noise)
  std::int64_t frames_ = 0;
  std::set<std::pair<int, std::string>> logged_;  ///< (agent, fallback) already reported
};

}  // namespace codiff::pipeline
