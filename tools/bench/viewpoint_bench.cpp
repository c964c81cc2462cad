// viewpoint_bench [--scenario FILE] [--seeds A,B,...] [--frames N] [--scan-every K]
//                 [--weights FILE] [--fusion-weights FILE]
// What the frame a sweep is encoded in does to the boxes only a partner sees (>= 10 of its
// points, none of the ego's), with true poses and no delay. The same partner sweep through:
//   late      the detector in the partner's own frame, its boxes moved into the ego's;
//   moved     the detector on the sweep moved into the ego's frame first (early fusion's input
//             and OpenCOOD's proj_first, without the ego's points);
//   moved/f   the same on F-Cooper's weights, alone (what its encoder and heads make of it);
//   fcooper/s F-Cooper's max of the ego's map and the partner's map of its own frame, warped
//             (codiff run --feature-frame sender);
//   fcooper/e the same with the partner's map encoded in the ego's frame (--feature-frame ego).
// Per row: the share of those boxes a detection overlaps by BEV IoU >= 0.5, and the median
// heading error (modulo 180°) of each box's best-overlapping detection (IoU >= 0.1), with the
// ratio against late's measured in the same run. A detector whose heading did not depend on the
// frame would give every row late's errors.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/bev_box.h"
#include "pipeline/cooperative/fusion.h"
#include "pipeline/detector/detector.h"
#include "pipeline/frame_source.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/ground_truth.h"
#include "pipeline/statistics.h"
#include "sim/error.h"
#include "sim/scenario.h"

namespace {

namespace cp = codiff::pipeline;
namespace cf = codiff::pipeline::fusion;

struct Row {
  explicit Row(const char* n) : name(n) {}
  const char* name;
  int found = 0, boxes = 0;
  std::vector<double> heading_deg;
};

// Counts `boxes` against `detections` (both in the ego's G, planar).
void Score(const std::vector<cp::Box3d>& boxes, const std::vector<cp::Detection>& detections,
           Row* row) {
  for (const cp::Box3d& truth : boxes) {
    double best = 0.0;
    const cp::Detection* match = nullptr;
    for (const cp::Detection& d : detections) {
      const double iou = cp::BevIou(truth, d.box);
      if (iou > best) best = iou, match = &d;
    }
    ++row->boxes;
    if (best >= 0.5) ++row->found;
    if (best >= 0.1) {
      const double error = std::remainder(match->box.yaw - truth.yaw, M_PI);
      row->heading_deg.push_back(std::abs(error) * 180.0 / M_PI);
    }
  }
}

std::vector<int> ParseSeeds(const std::string& text) {
  std::vector<int> seeds;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    char* end = nullptr;
    const long s = std::strtol(item.c_str(), &end, 10);
    if (item.empty() || *end != '\0' || s < 0) {
      throw codiff::MakeError("--seeds: expected comma-separated whole numbers >= 0, got '", text,
                              "'");
    }
    seeds.push_back(static_cast<int>(s));
  }
  return seeds;
}

}  // namespace

int main(int argc, char** argv) try {
  std::string scenario_file = std::string(CODIFF_SOURCE_DIR) + "/scenarios/intersection.yaml";
  std::string weights = std::string(CODIFF_SOURCE_DIR) + "/models/pointpillars_cpu.pt";
  std::string fusion_weights = std::string(CODIFF_SOURCE_DIR) + "/models/fusion_fcooper.pt";
  std::string seeds_text = "21,22,23";
  int frames = 50, scan_every = 5;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (i + 1 >= argc) throw codiff::MakeError(flag, " needs a value (see the usage at the top)");
    const std::string value = argv[++i];
    if (flag == "--scenario") {
      scenario_file = value;
    } else if (flag == "--seeds") {
      seeds_text = value;
    } else if (flag == "--frames") {
      frames = std::atoi(value.c_str());
    } else if (flag == "--scan-every") {
      scan_every = std::atoi(value.c_str());
    } else if (flag == "--weights") {
      weights = value;
    } else if (flag == "--fusion-weights") {
      fusion_weights = value;
    } else {
      throw codiff::MakeError("unknown flag ", flag, " (see the usage at the top)");
    }
  }
  if (frames < 1 || scan_every < 1) {
    throw codiff::MakeError("--frames and --scan-every: expected whole numbers >= 1");
  }
  const std::vector<int> seeds = ParseSeeds(seeds_text);
  const cp::Detector detector = cp::Detector::Load(weights);
  const cp::Detector fcooper = cp::Detector::Load(fusion_weights);
  codiff::sim::Scenario scenario = codiff::sim::LoadScenario(scenario_file);
  scenario.frames = frames;
  codiff::sim::EvaluationConfig eval = scenario.evaluation;
  const cp::GridConfig& g = detector.config().grid;
  eval.range = {g.x_min, g.y_min, -1e9, g.x_max, g.y_max, 1e9};

  Row rows[] = {Row("late"), Row("moved"), Row("moved/f"), Row("fcooper/s"), Row("fcooper/e")};
  int episodes = 0;
  for (const int seed : seeds) {
    cp::SimulatedFrames source(scenario, seed, scan_every);
    ++episodes;
    while (std::optional<cp::CooperativeFrame> frame = source.Next()) {
      if (frame->history_only) continue;
      const std::size_t ego = frame->IndexOfAgent(0, "viewpoint_bench ego");
      const cp::AgentFrame& e = frame->agents[ego];
      const double h = cp::SensorHeight(e);
      const std::vector<cp::GroundTruthBox> truth = cp::GroundTruth(*frame, ego, eval);
      const cf::FeatureMap ego_map = cf::EncodeAgent(fcooper, cp::MakeSample(e.cloud, h));
      for (std::size_t k = 0; k < frame->agents.size(); ++k) {
        if (k == ego) continue;
        const cp::AgentFrame& s = frame->agents[k];
        std::vector<cp::Box3d> only_partner;
        for (const cp::GroundTruthBox& b : truth) {
          if (b.points_per_agent[k] < 10 || b.points_per_agent[ego] > 0) continue;
          cp::Box3d box;
          box.center = b.center + Eigen::Vector3d(0, 0, h);  // L to G
          box.size = b.size, box.yaw = b.yaw;
          only_partner.push_back(box);
        }
        if (only_partner.empty()) continue;
        // late: boxes of the partner's own frame, moved into the ego's G.
        const Eigen::Isometry3d X_e_s = e.lidar.ToIsometry().inverse() * s.lidar.ToIsometry();
        const cp::DetectorSample own = cp::MakeSample(s.cloud, cp::SensorHeight(s));
        std::vector<cp::Detection> late;
        for (const cp::Detection& d : detector.DetectInGroundFrame(own)) {
          late.push_back(cp::TransformDetection(d, X_e_s, s.lidar.yaw - e.lidar.yaw));
        }
        Score(only_partner, late, &rows[0]);
        // moved: the same sweep in the ego's G, alone.
        const cp::DetectorSample moved =
            cp::EarlyFusionSample(e.lidar, codiff::lidar::PointCloud{}, h, {{s.lidar, &s.cloud}});
        Score(only_partner, detector.DetectInGroundFrame(moved), &rows[1]);
        Score(only_partner, fcooper.DetectInGroundFrame(moved), &rows[2]);
        // fcooper, the partner's map of its frame warped, or of the ego's frame.
        const cf::FeatureMap own_map = cf::EncodeAgent(fcooper, own);
        const cf::FeatureMap moved_map = cf::EncodeAgent(fcooper, moved);
        Score(
            only_partner,
            cf::IntermediateFusion(fcooper, "fcooper", {&ego_map, e.lidar}, {{&own_map, s.lidar}}),
            &rows[3]);
        Score(only_partner,
              cf::IntermediateFusion(fcooper, "fcooper", {&ego_map, e.lidar},
                                     {{&moved_map, e.lidar}}),
              &rows[4]);
      }
    }
  }
  std::printf("%s, seeds %s, %d ticks every %d, true poses, no delay; detector %s, fcooper %s\n",
              scenario_file.c_str(), seeds_text.c_str(), frames, scan_every, weights.c_str(),
              fusion_weights.c_str());
  std::printf(
      "boxes only a partner sees (>= 10 of its points, none of the ego's): %d over %d "
      "episodes\n",
      rows[0].boxes, episodes);
  std::printf("%-10s %8s %10s %14s %10s\n", "encoding", "IoU>=0.5", "vs late", "heading err °",
              "vs late");
  const double late_found = rows[0].boxes ? static_cast<double>(rows[0].found) / rows[0].boxes : 0;
  const double late_heading = cp::Percentile(rows[0].heading_deg, 0.5);
  for (const Row& r : rows) {
    const double found = r.boxes ? static_cast<double>(r.found) / r.boxes : 0.0;
    const double heading = cp::Percentile(r.heading_deg, 0.5);
    std::printf("%-10s %8.3f %9.2fx %14.1f %9.2fx\n", r.name, found,
                late_found > 0 ? found / late_found : 0.0, heading,
                late_heading > 0 ? heading / late_heading : 0.0);
  }
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "viewpoint_bench: error: %s\n", e.what());
  return 2;
}
