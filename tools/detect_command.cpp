// codiff detect [<scenario.yaml> | --data DIR] [--weights FILE] [--frames N]
//               [--seed S | --seeds S1,S2,...] [--ego K] [--min-points N] [--out PREFIX]
// Ego-only detection with the shipped (or a given) detector, scored by the project's evaluator:
// AP@0.3/0.5/0.7 overall and by distance, heading errors and recall by class, the calibration of
// the predicted variances, and the time per frame. With --seeds, one episode per seed (frame ids
// "SEED:TICK") and episode-bootstrap intervals of the AP. Writes PREFIX.json/.csv and the
// detections and ground truth in `codiff eval`'s format (PREFIX_detections.json, PREFIX_gt.json).
#include <chrono>
#include <cstdio>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "lidar/bev_image.h"
#include "pipeline/detector/detector.h"
#include "pipeline/detector/validation.h"
#include "pipeline/evaluator.h"
#include "pipeline/frame_source.h"
#include "pipeline/ground_truth.h"
#include "pipeline/run/run_spec.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/progress.h"
#include "tools/commands.h"
#include "tools/flags.h"

namespace codiff::tools {

namespace {

struct DetectFlags {
  std::string scenario;
  std::string data;
  std::string weights;  ///< empty: the shipped weights (ShippedWeights())
  int frames = -1;
  std::int64_t seed = -1;
  std::vector<std::int64_t> seeds;
  int ego = 0;
  int min_points = 5;
  int scan_every = 1;
  int threads = 2;
  std::string out;
  std::string png;
  int png_frame = 0;
};

nlohmann::ordered_json BoxJson(const pipeline::Box3d& b) {
  return {{"center", {b.center.x(), b.center.y(), b.center.z()}},
          {"size", {b.size.x(), b.size.y(), b.size.z()}},
          {"yaw", b.yaw}};
}

// The episodes to run, one per --seeds entry, else one, each opened when its turn comes (libsumo
// runs one simulation per process).
std::vector<std::function<std::unique_ptr<pipeline::FrameSource>()>> Episodes(
    const DetectFlags& flags, const pipeline::DetectorConfig& detector,
    const std::string& weights) {
  if (flags.scenario.empty() == flags.data.empty()) {
    throw MakeError("detect: give a scenario file or --data DIR (one of them)");
  }
  if (!flags.seeds.empty() && (flags.seed >= 0 || !flags.data.empty())) {
    throw MakeError("--seeds: not with --seed or --data");
  }
  pipeline::CheckSeeds(flags.seeds, "--seeds");
  std::vector<std::function<std::unique_ptr<pipeline::FrameSource>()>> episodes;
  if (!flags.data.empty()) {
    episodes.emplace_back(
        [dir = flags.data] { return std::make_unique<pipeline::DatasetFrames>(dir); });
    return episodes;
  }
  sim::Scenario scenario = sim::LoadScenario(flags.scenario);
  pipeline::RequireKnownClasses(detector, scenario, weights);
  if (flags.frames >= 0) scenario.frames = flags.frames;
  sim::Validate(scenario);
  std::vector<std::int64_t> seeds = flags.seeds;
  if (seeds.empty()) seeds.push_back(flags.seed);  // -1: the scenario's own
  for (const std::int64_t seed : seeds) {
    episodes.emplace_back([scenario, seed, scan_every = flags.scan_every] {
      return std::make_unique<pipeline::SimulatedFrames>(scenario, seed, scan_every);
    });
  }
  return episodes;
}

// What the episodes gave: the evaluator's frames, the detections and the truth the ego saw frame
// by frame, both in `codiff eval`'s format, the time spent detecting and each episode's source.
struct DetectRun {
  std::vector<pipeline::EvalFrame> frames;
  std::vector<std::vector<pipeline::Detection>> detections;
  std::vector<std::vector<pipeline::Box3d>> visible_truth;
  nlohmann::ordered_json det_json = nlohmann::ordered_json::array();
  nlohmann::ordered_json gt_json = nlohmann::ordered_json::array();
  double detect_seconds = 0.0;
  std::vector<std::string> described;
  std::string png;  // --png's picture, written with the other outputs
};

// Adds `boxes` to the evaluator's frame and returns them in `codiff eval`'s format.
nlohmann::ordered_json DetectionsJson(const std::vector<pipeline::Detection>& boxes,
                                      pipeline::EvalFrame* eval) {
  nlohmann::ordered_json dets = nlohmann::ordered_json::array();
  for (const pipeline::Detection& d : boxes) {
    eval->detections.push_back({d.box, d.score});
    nlohmann::ordered_json j = BoxJson(d.box);
    j["score"] = d.score;
    j["variance"] = {d.variance.x(), d.variance.y(), d.variance.z()};
    dets.push_back(std::move(j));
  }
  return dets;
}

// Adds the ground truth the ego has points on to the evaluator's frame and the boxes seen well
// enough to count to `visible`; returns the truth in `codiff eval`'s format.
nlohmann::ordered_json EgoTruthJson(const pipeline::CooperativeFrame& frame, std::size_t ego,
                                    const sim::EvaluationConfig& gt_config, int min_points,
                                    pipeline::EvalFrame* eval,
                                    std::vector<pipeline::Box3d>* visible) {
  eval->ground_truth =
      pipeline::SingleAgentEvalFrame(frame, ego, {}, gt_config, min_points, "").ground_truth;
  nlohmann::ordered_json gts = nlohmann::ordered_json::array();
  for (const pipeline::GtBox& box : eval->ground_truth) {
    if (box.visible) visible->push_back(box.box);
    nlohmann::ordered_json j = BoxJson(box.box);
    j["visible"] = box.visible;
    j["class"] = box.cls;
    gts.push_back(std::move(j));
  }
  return gts;
}

// The ego's sweep, the ground truth and the detections of one frame, as PNG bytes.
std::string DetectionPng(const pipeline::GridConfig& grid, const pipeline::CooperativeFrame& frame,
                         const pipeline::AgentFrame& agent,
                         const std::vector<pipeline::Detection>& boxes) {
  lidar::BevOptions bev;
  bev.half_extent = 0.5 * (grid.x_max - grid.x_min);
  for (const pipeline::Detection& d : boxes) {
    bev.overlay.push_back(
        {d.box.center.x(), d.box.center.y(), d.box.size.x(), d.box.size.y(), d.box.yaw, d.score});
  }
  bev.caption = "detections (orange) vs ground truth (green: hit by the sweep)";
  return lidar::EncodeBevPng(agent.cloud, frame.actors, bev);
}

// Detects in the ego's sweep of `frame`, timed, and adds the frame to `run`.
void DetectFrame(const DetectFlags& flags, const pipeline::Detector& detector,
                 const sim::EvaluationConfig& gt_config, const pipeline::CooperativeFrame& frame,
                 const std::string& id_prefix, DetectRun* run) {
  const std::size_t ego = frame.IndexOfAgent(flags.ego, "detect --ego");
  const pipeline::AgentFrame& agent = frame.agents[ego];
  const auto start = std::chrono::steady_clock::now();
  std::vector<pipeline::Detection> boxes =
      detector.DetectInLidarFrame(agent.cloud, pipeline::SensorHeight(agent));
  run->detect_seconds +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  pipeline::EvalFrame eval;
  eval.id = id_prefix + std::to_string(frame.tick);
  nlohmann::ordered_json dets = DetectionsJson(boxes, &eval);
  run->visible_truth.emplace_back();
  nlohmann::ordered_json gts =
      EgoTruthJson(frame, ego, gt_config, flags.min_points, &eval, &run->visible_truth.back());
  if (!flags.png.empty() && static_cast<int>(run->frames.size()) == flags.png_frame) {
    run->png = DetectionPng(detector.config().grid, frame, agent, boxes);
  }
  run->det_json.push_back({{"id", eval.id}, {"boxes", std::move(dets)}});
  run->gt_json.push_back({{"id", eval.id}, {"boxes", std::move(gts)}});
  run->frames.push_back(std::move(eval));
  run->detections.push_back(std::move(boxes));
}

// Runs the episodes one after the other, `source` being the first one already open.
DetectRun DetectEpisodes(
    const DetectFlags& flags, const pipeline::Detector& detector,
    const std::vector<std::function<std::unique_ptr<pipeline::FrameSource>()>>& episodes,
    std::unique_ptr<pipeline::FrameSource> source, std::size_t total_frames) {
  sim::EvaluationConfig gt_config;
  gt_config.range = pipeline::GridTruthRange(detector.config().grid);
  DetectRun run;
  ProgressBar progress("detect", static_cast<std::int64_t>(total_frames));
  for (std::size_t episode = 0; episode < episodes.size(); ++episode) {
    if (!source) source = episodes[episode]();
    const std::string id_prefix =
        flags.seeds.empty() ? "" : std::to_string(flags.seeds[episode]) + ":";
    while (std::optional<pipeline::CooperativeFrame> frame = source->Next()) {
      DetectFrame(flags, detector, gt_config, *frame, id_prefix, &run);
      progress.Update(static_cast<std::int64_t>(run.frames.size()));
    }
    run.described.push_back(source->Describe());
    source.reset();  // closes its simulation before the next episode starts one
  }
  progress.Finish();
  return run;
}

// Box precision, recall by class and the episode-bootstrap intervals, for tables and scripts.
nlohmann::ordered_json QualityJson(const std::string& weights, std::size_t episodes,
                                   std::size_t frames, double ms_per_frame,
                                   const pipeline::BoxErrors& e,
                                   const std::vector<pipeline::ClassRecall>& recall,
                                   const std::vector<pipeline::ApInterval>& intervals,
                                   const std::vector<double>& iou_thresholds) {
  nlohmann::ordered_json quality = {{"weights", weights},
                                    {"episodes", episodes},
                                    {"frames", frames},
                                    {"ms_per_frame", ms_per_frame},
                                    {"matched_at_0.5", e.matched},
                                    {"median_heading_deg", e.median_heading_deg},
                                    {"p90_heading_deg", e.p90_heading_deg},
                                    {"flip_rate", e.flip_rate},
                                    {"median_centre_m", e.median_centre_m},
                                    {"median_length_error_m", e.median_length_error_m}};
  for (const pipeline::ClassRecall& r : recall) {
    quality["recall_by_class"][r.cls] = {
        {"ground_truth", r.ground_truth}, {"found", r.found}, {"recall", r.recall()}};
  }
  for (std::size_t k = 0; k < intervals.size(); ++k) {
    const pipeline::ApInterval& i = intervals[k];
    char key[16];
    std::snprintf(key, sizeof(key), "ap@%.1f", iou_thresholds[k]);
    quality[key] = {{"ap", pipeline::ApJson(i.value)}, {"low", i.low}, {"high", i.high}};
  }
  return quality;
}

// Writes PREFIX.json/.csv, the detections and ground truth, the quality file and --png's picture,
// all or none (an interrupt must not leave a picture without its results).
void WriteDetectFiles(const DetectFlags& flags, const DetectRun& run,
                      const pipeline::EvalResult& result, const nlohmann::ordered_json& quality) {
  const std::string frame_name = "ego " + std::to_string(flags.ego) + " LiDAR";
  std::vector<std::pair<std::string, std::string>> files = {
      {flags.out + ".json", result.Json()},
      {flags.out + ".csv", result.Csv()},
      {flags.out + "_detections.json",
       nlohmann::ordered_json{{"frame", frame_name}, {"frames", run.det_json}}.dump(1)},
      {flags.out + "_gt.json",
       nlohmann::ordered_json{{"frame", frame_name}, {"frames", run.gt_json}}.dump(1)},
      {flags.out + "_quality.json", quality.dump(1) + "\n"}};
  if (!flags.png.empty()) files.emplace_back(flags.png, run.png);
  WriteFilesTogether(files);
  std::printf("wrote %s.json, .csv, _detections.json, _gt.json, _quality.json%s%s\n",
              flags.out.c_str(), flags.png.empty() ? "" : " and ", flags.png.c_str());
}

// Prints how well the predicted variances cover the errors and the time per frame.
void PrintCoverageAndTime(const pipeline::UncertaintyCoverage& coverage, double ms_per_frame,
                          std::size_t frames) {
  std::printf(
      "uncertainty: %lld matched (IoU >= 0.5); centre error within 1 sigma %.3f (x, y "
      "pooled; 0.683 if calibrated), yaw %.3f; median |error| %.3f m vs median sigma %.3f m\n",
      static_cast<long long>(coverage.matched), coverage.centre_within_1sigma,
      coverage.yaw_within_1sigma, coverage.median_centre_error, coverage.median_centre_sigma);
  std::printf("detector: %.1f ms per frame (%zu frames)\n", ms_per_frame, frames);
}

// Scores the run, prints the tables and, with --out, writes the files.
void ReportDetect(const DetectFlags& flags, const std::string& weights,
                  const pipeline::GridConfig& grid, std::size_t episodes, const DetectRun& run) {
  const pipeline::EvalOptions options = pipeline::SingleAgentEvalOptions(grid);
  const pipeline::EvalResult result = pipeline::Evaluate(run.frames, options);
  const pipeline::UncertaintyCoverage coverage =
      pipeline::MeasureCoverage(run.detections, run.visible_truth);
  for (const std::string& description : run.described) {
    std::printf("ego-only detection: %s, ego %d, weights %s\n", description.c_str(), flags.ego,
                weights.c_str());
  }
  std::printf(
      "ground truth: vehicles in the %gx%g m grid with >= %d ego points (1..%d: don't care)\n",
      grid.x_max - grid.x_min, grid.y_max - grid.y_min, flags.min_points, flags.min_points - 1);
  std::printf("%s", result.Table().c_str());
  const pipeline::BoxErrors box_errors = pipeline::MeasureBoxErrors(run.frames, 0.5, options);
  const std::vector<pipeline::ClassRecall> recall =
      pipeline::RecallByClass(run.frames, 0.5, 0.3, options);
  std::printf("%s", pipeline::BoxQualityTable(box_errors, recall).c_str());
  // Intervals need several episodes to say anything; the quality file keeps them either way.
  std::vector<pipeline::ApInterval> intervals;
  if (episodes > 1 || !flags.out.empty()) intervals = pipeline::BootstrapAps(run.frames, options);
  if (episodes > 1) {
    std::printf("%s", pipeline::BootstrapTable(options.iou_thresholds, intervals, false).c_str());
  }
  const std::size_t n = run.frames.size();
  const double ms_per_frame = n == 0 ? 0.0 : 1e3 * run.detect_seconds / n;
  PrintCoverageAndTime(coverage, ms_per_frame, n);
  if (flags.out.empty()) {
    if (!flags.png.empty()) WriteFileAtomically(flags.png, run.png);
    return;
  }
  WriteDetectFiles(flags, run, result,
                   QualityJson(weights, episodes, n, ms_per_frame, box_errors, recall, intervals,
                               options.iou_thresholds));
}

void RunDetect(const DetectFlags& flags) {
  if (!flags.out.empty()) CheckWritable(flags.out + ".json");  // before the run, not after it
  if (!flags.png.empty()) CheckWritable(flags.png);
  pipeline::SetDetectorThreads(flags.threads);
  const std::string weights = WeightsOrShipped(flags.weights);
  const pipeline::Detector detector = pipeline::Detector::Load(weights);
  const std::vector<std::function<std::unique_ptr<pipeline::FrameSource>()>> episodes =
      Episodes(flags, detector.config(), weights);
  // Every episode of a scenario has as many frames as the first.
  std::unique_ptr<pipeline::FrameSource> source = episodes[0]();
  const std::size_t total_frames = source->size() * episodes.size();
  if (!flags.png.empty() && flags.png_frame >= static_cast<int>(total_frames)) {
    throw MakeError("--png-frame: expected an evaluated frame below ", total_frames, ", got ",
                    flags.png_frame);
  }
  const DetectRun run = DetectEpisodes(flags, detector, episodes, std::move(source), total_frames);
  ReportDetect(flags, weights, detector.config().grid, episodes.size(), run);
}

}  // namespace

void AddDetectCommand(CLI::App* app) {
  auto flags = std::make_shared<DetectFlags>();
  CLI::App* cmd = app->add_subcommand("detect", "Ego-only detection, scored against ground truth");
  cmd->add_option("scenario", flags->scenario, "scenario YAML to simulate");
  cmd->add_option("--data", flags->data, "OPV2V-format scenario folder instead");
  cmd->add_option("--weights", flags->weights, "detector weights (default: the shipped ones)");
  cmd->add_option("--frames", flags->frames, "ticks to simulate")->check(IntAtLeast(1));
  cmd->add_option("--seed", flags->seed, "random seed (default: the scenario's)")->check(Seed());
  cmd->add_option("--seeds", flags->seeds,
                  "one episode per seed, pooled, with episode-bootstrap intervals")
      ->delimiter(',')
      ->check(Seed());
  cmd->add_option("--ego", flags->ego, "agent id of the ego (default 0)");
  cmd->add_option("--min-points", flags->min_points, "ego points for a box to count (default 5)")
      ->check(IntAtLeast(1));
  cmd->add_option("--scan-every", flags->scan_every, "evaluate every N-th tick")
      ->check(IntAtLeast(1));
  cmd->add_option("--threads", flags->threads, "libtorch threads")->check(IntAtLeast(1));
  cmd->add_option("--out", flags->out, "write PREFIX.json/.csv and PREFIX_{detections,gt}.json");
  cmd->add_option("--png", flags->png, "BEV picture of one frame: sweep, ground truth, detections");
  cmd->add_option("--png-frame", flags->png_frame, "which evaluated frame to draw (default 0)")
      ->check(IntAtLeast(0));
  cmd->callback([flags] { RunDetect(*flags); });
}

}  // namespace codiff::tools
