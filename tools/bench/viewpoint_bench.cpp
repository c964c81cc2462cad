// viewpoint_bench [--scenario FILE] [--seeds A,B,...] [--frames N] [--scan-every K]
//                 [--weights FILE] [--methods M,...] [--fusion-weights METHOD=FILE ...]
// What the frame a sweep is encoded in, and a fusion method's network, do to the boxes only a
// partner sees (>= 10 of its points, none of the ego's), with true poses and no delay. The same
// partner sweep through:
//   late      the detector in the partner's own frame, its boxes moved into the ego's;
//   moved     the detector on the sweep moved into the ego's frame first (early fusion's input
//             and OpenCOOD's proj_first, without the ego's points);
// and for each fusion method M (default fcooper, attfuse, v2xvit, codiff; each on its shipped
// models/fusion_M.pt unless --fusion-weights names another file):
//   M/alone   the partner's map of the ego's frame as the only map, through M's fusion and heads
//             (what M's encoder and heads make of the partner's view by itself);
//   M/ego     M's fusion of the ego's map and that partner map (codiff run's default,
//             --feature-frame ego);
//   M/sender  the same with the partner's map of its own frame, warped (--feature-frame sender).
//   M/observed for attfuse and the TCM's methods: the same as M/ego with AttFuse over the agents
//             whose sweep observed each cell (tcm.base "observed"; the TCM's other rows run
//             on "all").
// M/ego below M/alone is what fusing with the ego's map costs a box the ego does not see.
// Per row: the share of those boxes a detection overlaps by BEV IoU >= 0.5, and the median
// heading error (modulo 180°) of each box's best-overlapping detection (IoU >= 0.1), with the
// ratio against late's measured in the same run. A detector whose heading did not depend on the
// frame would give every row late's errors.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/bev_box.h"
#include "pipeline/cooperative/fusion.h"
#include "pipeline/detector/detector.h"
#include "pipeline/frame_source.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/fusion/feature_map_impl.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/ground_truth.h"
#include "pipeline/statistics.h"
#include "pipeline/tcm/tcm_config.h"
#include "sim/base/error.h"
#include "sim/scenario.h"
#include "tools/shipped.h"

namespace {

namespace cp = codiff::pipeline;
namespace cf = codiff::pipeline::fusion;

struct Row {
  explicit Row(std::string n) : name(std::move(n)) {}
  std::string name;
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

std::vector<std::string> SplitCommas(const std::string& text) {
  std::vector<std::string> items;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) items.push_back(item);
  return items;
}

std::vector<int> ParseSeeds(const std::string& text) {
  std::vector<int> seeds;
  for (const std::string& item : SplitCommas(text)) {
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

// A fusion method's network and what it made of one partner's sweep.
struct Method {
  std::string name;
  std::unique_ptr<cp::Detector> network;
  Row alone, ego, sender, observed;
  Method(std::string n, std::unique_ptr<cp::Detector> d)
      : name(n),
        network(std::move(d)),
        alone(n + "/alone"),
        ego(n + "/ego"),
        sender(n + "/sender"),
        observed(n + "/observed") {}
};

void PrintUsage() {
  std::printf(
      "usage: viewpoint_bench [--scenario FILE] [--seeds A,B,...] [--frames N] [--scan-every K]\n"
      "                       [--weights FILE] [--methods M,...] [--fusion-weights METHOD=FILE "
      "...]\n"
      "Of the boxes only a partner sees, the share found at BEV IoU 0.5 and the heading error:\n"
      "late and moved detector passes, then each fusion method on the partner's map alone, fused\n"
      "with the ego's (ego-frame map) and fused from the partner's own frame (warped). Methods:\n"
      "default fcooper,attfuse,v2xvit,codiff; weights models/fusion_M.pt unless "
      "--fusion-weights.\n");
}

struct Flags {
  std::string scenario_file = codiff::tools::ShippedScenario("intersection.yaml");
  std::string weights = codiff::tools::ShippedWeights();
  std::string seeds_text = "21,22,23", methods_text = "fcooper,attfuse,v2xvit,codiff";
  std::map<std::string, std::string> fusion_weights;  // method -> file
  int frames = 50, scan_every = 5;
};

// The flags, or nullopt after printing the usage for --help. @throws codiff::Error for a flag
// without its value, an unknown one, a malformed --fusion-weights or a count below 1.
std::optional<Flags> ParseFlags(int argc, char** argv) {
  Flags flags;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") {
      PrintUsage();
      return std::nullopt;
    }
    if (i + 1 >= argc) throw codiff::MakeError(flag, " needs a value (viewpoint_bench --help)");
    const std::string value = argv[++i];
    if (flag == "--scenario") {
      flags.scenario_file = value;
    } else if (flag == "--seeds") {
      flags.seeds_text = value;
    } else if (flag == "--frames") {
      flags.frames = std::atoi(value.c_str());
    } else if (flag == "--scan-every") {
      flags.scan_every = std::atoi(value.c_str());
    } else if (flag == "--weights") {
      flags.weights = value;
    } else if (flag == "--methods") {
      flags.methods_text = value;
    } else if (flag == "--fusion-weights") {
      const std::size_t eq = value.find('=');
      if (eq == std::string::npos || eq == 0 || eq + 1 == value.size()) {
        throw codiff::MakeError("--fusion-weights: expected METHOD=FILE, got '", value, "'");
      }
      flags.fusion_weights[value.substr(0, eq)] = value.substr(eq + 1);
    } else {
      throw codiff::MakeError("unknown flag ", flag, " (viewpoint_bench --help)");
    }
  }
  if (flags.frames < 1 || flags.scan_every < 1) {
    throw codiff::MakeError("--frames and --scan-every: expected whole numbers >= 1");
  }
  return flags;
}

// The --methods' networks, each on --fusion-weights' file or its shipped weights. @throws
// codiff::Error for a method that is not a feature-fusion one whose senders send their map, a
// --fusion-weights not among them, or no shipped weights.
std::vector<Method> LoadMethods(const Flags& flags) {
  const std::vector<std::string>& known = cf::IntermediateMethods();
  const std::vector<std::string> names = SplitCommas(flags.methods_text);
  for (const auto& [m, file] : flags.fusion_weights) {
    if (std::find(names.begin(), names.end(), m) == names.end()) {
      throw codiff::MakeError("--fusion-weights: '", m, "' is not among --methods");
    }
  }
  std::vector<Method> methods;
  for (const std::string& m : names) {
    if (std::find(known.begin(), known.end(), m) == known.end() || cf::SendsLatent(m)) {
      throw codiff::MakeError("--methods: '", m,
                              "' is not a feature-fusion method whose senders send their map");
    }
    // codiff-base and codiff-latent run on codiff's weights.
    const auto given = flags.fusion_weights.find(m);
    const std::string file =
        given != flags.fusion_weights.end()
            ? given->second
            : codiff::tools::FindShippedWeights("fusion_" +
                                                std::string(cf::UsesTcm(m) ? "codiff" : m) + ".pt");
    if (file.empty()) throw codiff::MakeError("--methods: no shipped weights for '", m, "'");
    methods.emplace_back(m, std::make_unique<cp::Detector>(cf::LoadMethodWeights(file)));
    // M/ego and M/sender fuse as plain AttFuse does; M/observed switches to "observed".
    if (cf::UsesTcm(m)) cf::SetTcmBase(methods.back().network.get(), "all");
  }
  return methods;
}

// One partner's sweep of a frame as the rows take it: the boxes only it sees (in the ego's G),
// its own sample and the sweep moved into the ego's frame, and the two agents' poses.
struct Partner {
  std::vector<cp::Box3d> only_partner;
  cp::DetectorSample own, moved;
  const cp::AgentFrame* ego = nullptr;
  const cp::AgentFrame* sender = nullptr;
  bool rsu = false;  ///< the partner is a roadside unit
};

// The truth boxes >= 10 of partner k's points and none of the ego's are on, in the ego's G.
std::vector<cp::Box3d> OnlyPartnerSees(const std::vector<cp::GroundTruthBox>& truth,
                                       std::size_t ego, std::size_t k, double h) {
  std::vector<cp::Box3d> only_partner;
  for (const cp::GroundTruthBox& b : truth) {
    if (b.points_per_agent[k] < 10 || b.points_per_agent[ego] > 0) continue;
    cp::Box3d box;
    box.center = b.center + Eigen::Vector3d(0, 0, h);  // L to G
    box.size = b.size, box.yaw = b.yaw;
    only_partner.push_back(box);
  }
  return only_partner;
}

// The detector rows: late (boxes of the partner's own frame, moved into the ego's G) and moved
// (the same sweep in the ego's G, alone).
void ScoreDetector(const cp::Detector& detector, const Partner& p, Row* late, Row* moved) {
  const cp::AgentFrame& e = *p.ego;
  const cp::AgentFrame& s = *p.sender;
  const Eigen::Isometry3d X_e_s = e.lidar.ToIsometry().inverse() * s.lidar.ToIsometry();
  std::vector<cp::Detection> late_boxes;
  for (const cp::Detection& d : detector.DetectInGroundFrame(p.own)) {
    late_boxes.push_back(cp::TransformDetection(d, X_e_s, s.lidar.yaw - e.lidar.yaw));
  }
  Score(p.only_partner, late_boxes, late);
  Score(p.only_partner, detector.DetectInGroundFrame(p.moved), moved);
}

// M/observed: AttFuse (codiff's base) over the agents that observed each cell, for AttFuse
// itself and for the TCM's methods (their base switched to "observed" for the row).
void ScoreObserved(Method& m, const cf::FeatureMap& ego_map, const cf::PlacedMap& ego_placed,
                   const cf::FeatureMap& moved_map, const Partner& p) {
  // AttFuse is the TCM's base fusion: the method whose weights a new TCM starts from.
  const bool tcm_base = m.name == cp::tcm::kBaseTrainedFor;
  if (!tcm_base && !cf::UsesTcm(m.name)) return;
  if (tcm_base) {
    torch::NoGradGuard no_grad;
    const cp::DetectorConfig& c = m.network->config();
    cf::LevelAgents agents(c, {ego_map.impl()->features}, ego_placed.infrastructure,
                           ego_map.impl()->observed);
    agents.Add({moved_map.impl()->features}, {0, 0, 0}, p.rsu, 0.0, moved_map.impl()->observed);
    const torch::Tensor fused = cf::AttentionFusion(agents.levels()[0], true);
    Score(p.only_partner,
          cp::net::DecodeDetections(c, cp::net::Heads(*m.network, fused.unsqueeze(0))),
          &m.observed);
  } else {
    cf::SetTcmBase(m.network.get(), "observed");
    Score(p.only_partner,
          cf::IntermediateFusion(*m.network, m.name, ego_placed,
                                 {{&moved_map, p.ego->lidar, 0.0, p.rsu}}),
          &m.observed);
    cf::SetTcmBase(m.network.get(), "all");
  }
}

// A fusion method's rows on the partner's sweep: alone, fused with the ego's map in the ego's
// frame and from the partner's own frame, and observed.
void ScoreMethod(Method& m, const cf::FeatureMap& ego_map, const Partner& p) {
  const cp::AgentFrame& e = *p.ego;
  const cf::FeatureMap own_map = cf::EncodeAgent(*m.network, p.own);
  const cf::FeatureMap moved_map = cf::EncodeAgent(*m.network, p.moved);
  const cf::PlacedMap ego_placed{&ego_map, e.lidar, 0.0, e.kind == codiff::sim::AgentKind::kRsu};
  Score(p.only_partner,
        cf::IntermediateFusion(*m.network, m.name, {&moved_map, e.lidar, 0.0, p.rsu}, {}),
        &m.alone);
  Score(p.only_partner,
        cf::IntermediateFusion(*m.network, m.name, ego_placed, {{&moved_map, e.lidar, 0.0, p.rsu}}),
        &m.ego);
  Score(p.only_partner,
        cf::IntermediateFusion(*m.network, m.name, ego_placed,
                               {{&own_map, p.sender->lidar, 0.0, p.rsu}}),
        &m.sender);
  ScoreObserved(m, ego_map, ego_placed, moved_map, p);
}

// Every row on one frame: each partner of agent 0 with a box only it sees.
void ScoreFrame(const cp::CooperativeFrame& frame, const cp::Detector& detector,
                const codiff::sim::EvaluationConfig& eval, std::vector<Method>* methods, Row* late,
                Row* moved) {
  const std::size_t ego = frame.IndexOfAgent(0, "viewpoint_bench ego");
  const cp::AgentFrame& e = frame.agents[ego];
  const double h = cp::SensorHeight(e);
  const std::vector<cp::GroundTruthBox> truth = cp::GroundTruth(frame, ego, eval);
  const cp::DetectorSample ego_sample = cp::MakeSample(e.cloud, h);
  std::vector<cf::FeatureMap> ego_maps;
  for (const Method& m : *methods) ego_maps.push_back(cf::EncodeAgent(*m.network, ego_sample));
  for (std::size_t k = 0; k < frame.agents.size(); ++k) {
    if (k == ego) continue;
    const cp::AgentFrame& s = frame.agents[k];
    Partner p;
    p.only_partner = OnlyPartnerSees(truth, ego, k, h);
    if (p.only_partner.empty()) continue;
    p.ego = &e, p.sender = &s, p.rsu = s.kind == codiff::sim::AgentKind::kRsu;
    p.own = cp::MakeSample(s.cloud, cp::SensorHeight(s));
    p.moved = cp::EarlyFusionSample(e.lidar, codiff::lidar::PointCloud{}, h, {{s.lidar, &s.cloud}});
    ScoreDetector(detector, p, late, moved);
    for (std::size_t i = 0; i < methods->size(); ++i) ScoreMethod((*methods)[i], ego_maps[i], p);
  }
}

// The rows' table: the share found and the median heading error, each against late's.
void PrintRows(const Row& late, const Row& moved, const std::vector<Method>& methods) {
  std::printf("%-18s %8s %10s %14s %10s\n", "encoding", "IoU>=0.5", "vs late", "heading err °",
              "vs late");
  const double late_found = late.boxes ? static_cast<double>(late.found) / late.boxes : 0;
  const double late_heading = cp::Percentile(late.heading_deg, 0.5);
  auto print = [&](const Row& r) {
    const double found = r.boxes ? static_cast<double>(r.found) / r.boxes : 0.0;
    const double heading = cp::Percentile(r.heading_deg, 0.5);
    std::printf("%-18s %8.3f %9.2fx %14.1f %9.2fx\n", r.name.c_str(), found,
                late_found > 0 ? found / late_found : 0.0, heading,
                late_heading > 0 ? heading / late_heading : 0.0);
  };
  print(late);
  print(moved);
  for (const Method& m : methods) {
    print(m.alone), print(m.ego), print(m.sender);
    if (m.observed.boxes > 0) print(m.observed);
  }
}

}  // namespace

int main(int argc, char** argv) try {
  const std::optional<Flags> flags = ParseFlags(argc, argv);
  if (!flags) return 0;
  const std::vector<int> seeds = ParseSeeds(flags->seeds_text);
  std::vector<Method> methods = LoadMethods(*flags);
  const cp::Detector detector = cf::LoadMethodWeights(flags->weights);
  codiff::sim::Scenario scenario = codiff::sim::LoadScenario(flags->scenario_file);
  scenario.frames = flags->frames;
  codiff::sim::EvaluationConfig eval = scenario.evaluation;
  const cp::GridConfig& g = detector.config().grid;
  eval.range = {g.x_min, g.y_min, -1e9, g.x_max, g.y_max, 1e9};

  Row late("late"), moved("moved");
  int episodes = 0;
  for (const int seed : seeds) {
    cp::SimulatedFrames source(scenario, seed, flags->scan_every);
    ++episodes;
    while (std::optional<cp::CooperativeFrame> frame = source.Next()) {
      if (!frame->history_only) ScoreFrame(*frame, detector, eval, &methods, &late, &moved);
    }
  }
  std::printf("%s, seeds %s, %d ticks every %d, true poses, no delay; detector %s\n",
              flags->scenario_file.c_str(), flags->seeds_text.c_str(), flags->frames,
              flags->scan_every, flags->weights.c_str());
  std::printf(
      "boxes only a partner sees (>= 10 of its points, none of the ego's): %d over %d "
      "episodes\n",
      late.boxes, episodes);
  PrintRows(late, moved, methods);
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "viewpoint_bench: error: %s\n", e.what());
  return 2;
}
