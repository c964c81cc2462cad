#pragma once
// The online cooperative pipeline, one tick at a time (issue: SUMO -> LiDAR -> detector per agent
// -> channel -> aligner -> fusion -> evaluator, no disk):
//
//   CooperativeRunner runner(detector, scenario, config);
//   while (auto frame = source.Next()) runner.Process(std::move(*frame));
//   CooperativeReport report = runner.Report();   // AP per method x aligner x noise level
//
// Each tick every agent detects once on its own sweep; then, for each noise level, the ego
// receives the others' messages through the channel (pose noise, delay, loss, range, attackers),
// refuses invalid, stale and replayed ones (pipeline/cooperative/defence.h), calibrates the
// others' poses with each aligner, screens their boxes and points against its own free space
// and fuses with each method. Ground truth is at the current tick, in the ego's true LiDAR
// frame, inside the detector's grid.

#include <map>
#include <memory>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/cooperative/defence.h"
#include "pipeline/detector/detector.h"
#include "pipeline/evaluator.h"
#include "pipeline/frames.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/messages.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

struct CooperativeConfig {
  std::vector<std::string> methods{"none", "late", "early"};  ///< pipeline/cooperative/methods.h
  std::vector<std::string> aligners{"none", "pcm"};           ///< none | pcm | coalign | roco
  std::vector<double> noise_levels{0.0, 0.2,
                                   0.4};  ///< σt (m) = σr (degrees), as the paper's tables
  int ego = 0;                            ///< agent id of the ego
  int early_max_pillars =
      48000;  ///< pillar cap of the union when the single-sweep detector runs it
  calib::CalibrationConfig calibration;
  DefenceConfig defence;  ///< against faulty and adversarial senders (policy off: none)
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
  DefenceStats defence;  ///< messages used and refused (the same for every method)
  double fuse_ms = 0;    ///< the ego's fusion work per frame: placing, fusing, the heads, NMS
  double mbit_per_message = 0;  ///< mean size of a fused message (methods.h: what counts)
  ApInterval ap50_interval, ap70_interval;  ///< episode bootstrap (with >= 2 episodes)
};

/// One cell's AP minus another's on the same frames, with episode-bootstrap 95 % intervals.
struct CooperativeComparison {
  std::string cell, baseline;  ///< "method/aligner @ noise"
  ApInterval ap50, ap70;
};

struct CooperativeReport {
  std::string source;  ///< scenario, seed, channel: printed beside the numbers
  std::int64_t frames = 0;
  int episodes = 1;
  std::vector<CooperativeRow> rows;
  /// Every fusion cell against ego-only at its noise level, early against late with the same
  /// aligner and noise, and every cell at a noise level > 0 against itself at noise 0.
  std::vector<CooperativeComparison> comparisons;
  std::string Table() const;
  std::string Json() const;
};

class CooperativeRunner {
 public:
  /// `early`: the detector early fusion runs on the merged sweeps (weights trained on fused
  /// clouds, with their own pillar budget); null: `detector` with config.early_max_pillars.
  /// Both must outlive the runner.
  /// `feature`: weights fine-tuned for a feature method (`codiff train fusion`), by method; a
  /// method without uses `detector` as it is (zero-shot). Each must have been trained for its
  /// method (DetectorConfig::trained_for) or for a single agent.
  CooperativeRunner(const Detector& detector, const sim::Scenario& scenario,
                    const CooperativeConfig& config, const Detector* early = nullptr,
                    std::map<std::string, const Detector*> feature = {});
  /// Starts an episode (another seed): what follows shares no history with what came before,
  /// and its frames are named "EPISODE:TICK" so that the report can bootstrap over episodes.
  void BeginEpisode(const std::string& episode);
  void Process(CooperativeFrame frame);
  CooperativeReport Report(const std::string& source) const;

 private:
  using CellKey = std::tuple<std::string, std::string, double>;  // method, aligner, noise
  struct Incoming {  // a message past the defence's first stage
    const Message* message = nullptr;
    MessageContent content;
    std::map<std::string, fusion::FeatureMap> maps;  ///< by feature method: what it carries
  };
  struct CellCost {  // per cell: the ego's fusion time and the messages it fused
    double milliseconds = 0, bits = 0;
    std::int64_t frames = 0, messages = 0;
  };
  struct Level {  // one noise level of the current tick
    double noise;
    const AgentFrame* ego;
    sim::PlanarPose ego_pose;  ///< believed
    const std::vector<Detection>* ego_boxes;
    const std::map<std::string, fusion::FeatureMap>* ego_maps;  ///< by feature method
    const std::vector<GtBox>* truth;
    const Box3d* own_vehicle;        ///< the ego's body in E (null for an RSU): never a detection
    const FreeSpaceMap* free_space;  ///< null when the defence is off
    std::vector<Incoming> incoming;
    std::vector<std::pair<bool, std::string>> refused;  ///< (attacked, reason) at entry
  };
  void EvaluateLevel(double noise, std::size_t ego_index, const std::vector<GtBox>& truth,
                     const Box3d* own_vehicle, const FreeSpaceMap* free_space);
  void FuseWith(const std::string& name, const calib::CalibrationResult& result,
                const Level& level);
  void CountPoseErrors(const Level& level, const sim::Transmission& t,
                       const calib::AgentCalibration& c, PoseErrors* errors);
  void FuseFeatures(const std::string& aligner, const Level& level,
                    const std::vector<std::size_t>& kept,
                    const std::vector<sim::PlanarPose>& poses);
  const Detector& FeatureDetector(const std::string& method) const;
  std::vector<std::string> FeatureMethods() const;
  EvalFrame FrameOf(const Level& level, const std::vector<Detection>& boxes) const;
  bool Wants(const char* method) const;
  bool WantsFeatures() const { return !FeatureMethods().empty(); }
  bool WantsMessages() const;  ///< any method that fuses what others send

  const Detector& detector_;
  const Detector* early_;
  sim::Scenario scenario_;
  CooperativeConfig config_;
  std::map<std::string, std::unique_ptr<calib::Aligner>> aligners_;
  std::size_t history_capacity_;
  FrameHistory history_;
  std::string episode_;  ///< "" until BeginEpisode
  std::set<std::string> episodes_;
  std::map<std::int64_t, std::map<int, std::vector<Detection>>> detections_;  ///< tick -> agent
  std::map<std::string, const Detector*> feature_;
  /// tick -> agent -> feature method -> the map it sent
  std::map<std::int64_t, std::map<int, std::map<std::string, fusion::FeatureMap>>> features_;
  std::map<CellKey, CellCost> costs_;
  std::map<CellKey, std::vector<EvalFrame>> cells_;
  std::map<std::pair<std::string, double>, PoseErrors> pose_errors_;  ///< (aligner, noise)
  std::map<std::pair<std::string, double>, DefenceStats> defence_;    ///< (aligner, noise)
  std::map<double, MessageGuard> guards_;                             ///< per noise level
  std::int64_t frames_ = 0;
  std::set<std::pair<int, std::string>> logged_;  ///< (agent, fallback) already reported
};

}  // namespace codiff::pipeline
