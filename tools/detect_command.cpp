// codiff detect [<scenario.yaml> | --data DIR] [--weights FILE] [--frames N] [--seed S]
//               [--ego K] [--min-points N] [--out PREFIX]
// Ego-only detection with the shipped (or a given) detector, scored by the project's evaluator:
// AP@0.3/0.5/0.7 overall and by distance, the calibration of the predicted variances, and the
// time per frame. Writes PREFIX.json/.csv and the detections and ground truth in `codiff eval`'s
// format (PREFIX_detections.json, PREFIX_gt.json).
#include <chrono>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "lidar/bev_image.h"
#include "pipeline/detector/detector.h"
#include "pipeline/evaluator.h"
#include "pipeline/frame_source.h"
#include "pipeline/ground_truth.h"
#include "sim/error.h"
#include "sim/files.h"
#include "sim/progress.h"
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

std::unique_ptr<pipeline::FrameSource> OpenSource(const DetectFlags& flags) {
  if (flags.scenario.empty() == flags.data.empty()) {
    throw MakeError("detect: give a scenario file or --data DIR (one of them)");
  }
  if (!flags.data.empty()) return std::make_unique<pipeline::DatasetFrames>(flags.data);
  sim::Scenario scenario = sim::LoadScenario(flags.scenario);
  if (flags.frames >= 0) scenario.frames = flags.frames;
  sim::Validate(scenario);
  return std::make_unique<pipeline::SimulatedFrames>(scenario, flags.seed, flags.scan_every);
}

void RunDetect(const DetectFlags& flags) {
  pipeline::SetDetectorThreads(flags.threads);
  const std::string weights = WeightsOrShipped(flags.weights);
  const pipeline::Detector detector = pipeline::Detector::Load(weights);
  std::unique_ptr<pipeline::FrameSource> source = OpenSource(flags);
  if (!flags.png.empty() && flags.png_frame >= static_cast<int>(source->size())) {
    throw MakeError("--png-frame: expected an evaluated frame below ", source->size(), ", got ",
                    flags.png_frame);
  }
  const pipeline::GridConfig& grid = detector.config().grid;
  sim::EvaluationConfig gt_config;
  gt_config.range = pipeline::GridTruthRange(grid);

  std::vector<pipeline::EvalFrame> frames;
  std::vector<std::vector<pipeline::Detection>> detections;
  std::vector<std::vector<pipeline::Box3d>> visible_truth;
  nlohmann::ordered_json det_json = nlohmann::ordered_json::array();
  nlohmann::ordered_json gt_json = nlohmann::ordered_json::array();
  double detect_seconds = 0.0;
  ProgressBar progress("detect", source->size());
  while (std::optional<pipeline::CooperativeFrame> frame = source->Next()) {
    const std::size_t ego = frame->IndexOfAgent(flags.ego, "detect --ego");
    const pipeline::AgentFrame& agent = frame->agents[ego];
    const auto start = std::chrono::steady_clock::now();
    std::vector<pipeline::Detection> boxes =
        detector.Detect(agent.cloud, pipeline::SensorHeight(agent));
    detect_seconds +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

    pipeline::EvalFrame eval;
    eval.id = std::to_string(frame->tick);
    nlohmann::ordered_json dets = nlohmann::ordered_json::array();
    nlohmann::ordered_json gts = nlohmann::ordered_json::array();
    for (const pipeline::Detection& d : boxes) {
      eval.detections.push_back({d.box, d.score});
      nlohmann::ordered_json j = BoxJson(d.box);
      j["score"] = d.score;
      j["variance"] = {d.variance.x(), d.variance.y(), d.variance.z()};
      dets.push_back(std::move(j));
    }
    visible_truth.emplace_back();
    for (const pipeline::GroundTruthBox& g : pipeline::GroundTruth(*frame, ego, gt_config)) {
      if (g.points_per_agent[ego] == 0) continue;  // unseen: not part of ego-only evaluation
      pipeline::GtBox box;
      box.box = {g.center, g.size, g.yaw};
      box.visible = g.points_per_agent[ego] >= flags.min_points;  // seen by the ego itself
      if (box.visible) visible_truth.back().push_back(box.box);
      eval.ground_truth.push_back(box);
      nlohmann::ordered_json j = BoxJson(box.box);
      j["visible"] = box.visible;
      gts.push_back(std::move(j));
    }
    if (!flags.png.empty() && static_cast<int>(frames.size()) == flags.png_frame) {
      lidar::BevOptions bev;
      bev.half_extent = 0.5 * (grid.x_max - grid.x_min);
      for (const pipeline::Detection& d : boxes) {
        bev.overlay.push_back({d.box.center.x(), d.box.center.y(), d.box.size.x(), d.box.size.y(),
                               d.box.yaw, d.score});
      }
      bev.caption = "detections (orange) vs ground truth (green: hit by the sweep)";
      lidar::WriteBevPng(flags.png, agent.cloud, frame->actors, bev);
    }
    det_json.push_back({{"id", eval.id}, {"boxes", std::move(dets)}});
    gt_json.push_back({{"id", eval.id}, {"boxes", std::move(gts)}});
    frames.push_back(std::move(eval));
    detections.push_back(std::move(boxes));
    progress.Update(static_cast<std::int64_t>(frames.size()));
  }
  progress.Finish();

  pipeline::EvalOptions options;
  options.invisible = "ignore";
  options.range = pipeline::GridEvalRange(grid);
  const pipeline::EvalResult result = pipeline::Evaluate(frames, options);
  const pipeline::UncertaintyCoverage coverage =
      pipeline::MeasureCoverage(detections, visible_truth);
  std::printf("ego-only detection: %s, ego %d, weights %s\n", source->Describe().c_str(), flags.ego,
              weights.c_str());
  std::printf(
      "ground truth: vehicles in the %gx%g m grid with >= %d ego points (1..%d: don't care)\n",
      grid.x_max - grid.x_min, grid.y_max - grid.y_min, flags.min_points, flags.min_points - 1);
  std::printf("%s", result.Table().c_str());
  std::printf(
      "uncertainty: %lld matched (IoU >= 0.5); centre error within 1 sigma %.3f (x, y "
      "pooled; 0.683 if calibrated), yaw %.3f; median |error| %.3f m vs median sigma %.3f m\n",
      static_cast<long long>(coverage.matched), coverage.centre_within_1sigma,
      coverage.yaw_within_1sigma, coverage.median_centre_error, coverage.median_centre_sigma);
  std::printf("detector: %.1f ms per frame (%zu frames)\n",
              frames.empty() ? 0.0 : 1e3 * detect_seconds / frames.size(), frames.size());
  if (!flags.out.empty()) {
    sim::WriteFileAtomically(flags.out + ".json", result.Json());
    sim::WriteFileAtomically(flags.out + ".csv", result.Csv());
    const std::string frame_name = "ego " + std::to_string(flags.ego) + " LiDAR";
    sim::WriteFileAtomically(
        flags.out + "_detections.json",
        nlohmann::ordered_json{{"frame", frame_name}, {"frames", det_json}}.dump(1));
    sim::WriteFileAtomically(
        flags.out + "_gt.json",
        nlohmann::ordered_json{{"frame", frame_name}, {"frames", gt_json}}.dump(1));
    std::printf("wrote %s.json, .csv, _detections.json, _gt.json\n", flags.out.c_str());
  }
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
