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
// M/ego below M/alone is what fusing with the ego's map costs a box the ego does not see. For
// attfuse a last line gives, at those boxes' centre cells, the partner's plain softmax weight
// (0.5: the partner's car averaged evenly with the ego's empty road; near 0: the ego's row wins)
// and the norm of the ego's map there over the partner's (how much of the ego's view the
// average carries).
// Per row: the share of those boxes a detection overlaps by BEV IoU >= 0.5, and the median
// heading error (modulo 180°) of each box's best-overlapping detection (IoU >= 0.1), with the
// ratio against late's measured in the same run. A detector whose heading did not depend on the
// frame would give every row late's errors.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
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
#include "tools/flags.h"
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

// At each partner-only box's centre cell: the partner's plain AttFuse softmax weight, and the
// norm of the ego's map there over the partner's.
struct CentreCells {
  std::vector<double> partner_weight, norm_ratio;
};

// A fusion method's network and what it made of one partner's sweep.
struct Method {
  std::string name;
  std::unique_ptr<cp::Detector> network;
  Row alone, ego, sender, observed;
  CentreCells centres;  ///< attfuse only
  Method(std::string n, std::unique_ptr<cp::Detector> d)
      : name(n),
        network(std::move(d)),
        alone(n + "/alone"),
        ego(n + "/ego"),
        sender(n + "/sender"),
        observed(n + "/observed") {}
};

struct Flags {
  std::string scenario_file = codiff::tools::ShippedScenario("intersection.yaml");
  std::string weights = codiff::tools::ShippedWeights();
  std::vector<int> seeds{21, 22, 23};
  std::vector<std::string> methods{"fcooper", "attfuse", "v2xvit", "codiff"};
  std::map<std::string, std::string> fusion_weights;  // method -> file
  int frames = 50, scan_every = 5;
};

// The methods the bench can run: the feature-fusion ones whose senders send their map (the
// rows warp and fuse the partner's map; codiff-latent's senders send a latent).
std::vector<std::string> MapMethods() {
  std::vector<std::string> names;
  for (const std::string& m : cf::IntermediateMethods()) {
    if (!cf::SendsLatent(m)) names.push_back(m);
  }
  return names;
}

// --fusion-weights METHOD=FILE, both parts non-empty (LoadMethods checks that METHOD is among
// --methods).
CLI::Validator FusionWeightsEntry() {
  return CLI::Validator(
      [](std::string& entry) -> std::string {
        const std::size_t eq = entry.find('=');
        if (eq != std::string::npos && eq != 0 && eq + 1 < entry.size()) return "";
        return "expected METHOD=FILE, got '" + entry + "'";
      },
      "METHOD=FILE");
}

void AddFlags(CLI::App* app, Flags* flags) {
  using codiff::tools::IntAtLeast;
  app->add_option("--scenario", flags->scenario_file,
                  "scenario YAML (default the shipped intersection)");
  app->add_option("--seeds", flags->seeds, "episodes (comma-separated; default 21,22,23)")
      ->delimiter(',')
      ->check(codiff::tools::Seed());
  app->add_option("--frames", flags->frames, "ticks per episode (default 50)")
      ->check(IntAtLeast(1));
  app->add_option("--scan-every", flags->scan_every, "score every K-th tick (default 5)")
      ->check(IntAtLeast(1));
  app->add_option("--weights", flags->weights, "detector weights (default the shipped ones)");
  app->add_option("--methods", flags->methods,
                  "fusion methods (comma-separated; default fcooper,attfuse,v2xvit,codiff)")
      ->delimiter(',')
      ->check(codiff::tools::OneOf(MapMethods()));
  std::map<std::string, std::string>* files = &flags->fusion_weights;
  app->add_option_function<std::vector<std::string>>(
         "--fusion-weights",
         [files](const std::vector<std::string>& entries) {
           for (const std::string& e : entries) {
             (*files)[e.substr(0, e.find('='))] = e.substr(e.find('=') + 1);
           }
         },
         "METHOD=FILE: replaces the shipped models/fusion_METHOD.pt of one of --methods; may "
         "repeat")
      ->check(FusionWeightsEntry());
}

// The --methods' networks (MapMethods(), as AddFlags checked), each on --fusion-weights' file
// or its shipped weights. @throws codiff::Error for a --fusion-weights not among them, or no
// shipped weights.
std::vector<Method> LoadMethods(const Flags& flags) {
  const std::vector<std::string>& names = flags.methods;
  for (const auto& [m, file] : flags.fusion_weights) {
    if (std::find(names.begin(), names.end(), m) == names.end()) {
      throw codiff::MakeError("--fusion-weights: '", m, "' is not among --methods");
    }
  }
  std::vector<Method> methods;
  for (const std::string& m : names) {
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

// Each box's centre cell as plain AttFuse sees it (`agents`: the ego, then one partner).
void AddCentreCells(const cp::DetectorConfig& c, const std::vector<cf::AgentMap>& agents,
                    const std::vector<cp::Box3d>& boxes, CentreCells* out) {
  const torch::Tensor weights = cf::AttentionWeights(agents);
  const torch::Tensor ego_norm = agents[0].features.norm(2, 0);
  const torch::Tensor partner_norm = agents[1].features.norm(2, 0);
  const double cell = c.head_cell();
  for (const cp::Box3d& b : boxes) {
    const double fx = std::floor((b.center.x() - c.grid.x_min) / cell);
    const double fy = std::floor((b.center.y() - c.grid.y_min) / cell);
    if (fx < 0 || fy < 0 || fx >= c.head_nx() || fy >= c.head_ny()) continue;
    const std::int64_t ix = static_cast<std::int64_t>(fx), iy = static_cast<std::int64_t>(fy);
    out->partner_weight.push_back(weights[1][iy][ix].item<double>());
    out->norm_ratio.push_back(ego_norm[iy][ix].item<double>() /
                              std::max(partner_norm[iy][ix].item<double>(), 1e-9));
  }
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
    AddCentreCells(c, agents.levels()[0], p.only_partner, &m.centres);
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
  for (const Method& m : methods) {
    const std::vector<double>& w = m.centres.partner_weight;
    if (w.empty()) continue;
    const double below = std::count_if(w.begin(), w.end(), [](double v) { return v < 0.1; });
    std::printf(
        "%s/ego at those boxes' centre cells: the partner's softmax weight median %.3f, p10 %.3f, "
        "p90 %.3f, below 0.1 for %.1f %% (0.5: an even average with the ego's map); the ego's "
        "map norm over the partner's median %.3f, p90 %.3f\n",
        m.name.c_str(), cp::Percentile(w, 0.5), cp::Percentile(w, 0.1), cp::Percentile(w, 0.9),
        100.0 * below / w.size(), cp::Percentile(m.centres.norm_ratio, 0.5),
        cp::Percentile(m.centres.norm_ratio, 0.9));
  }
}

}  // namespace

int main(int argc, char** argv) {
  Flags flags;
  CLI::App app(
      "Of the boxes only a partner sees, the share found at BEV IoU 0.5 and the heading error: "
      "late and moved detector passes, then each fusion method on the partner's map alone, fused "
      "with the ego's (ego-frame map) and fused from the partner's own frame (warped). Methods: "
      "default fcooper,attfuse,v2xvit,codiff; weights models/fusion_M.pt unless --fusion-weights.",
      "viewpoint_bench");
  AddFlags(&app, &flags);
  return codiff::tools::RunBench(app, argc, argv, [&] {
    std::vector<Method> methods = LoadMethods(flags);
    const cp::Detector detector = cf::LoadMethodWeights(flags.weights);
    codiff::sim::Scenario scenario = codiff::sim::LoadScenario(flags.scenario_file);
    scenario.frames = flags.frames;
    codiff::sim::EvaluationConfig eval = scenario.evaluation;
    const cp::GridConfig& g = detector.config().grid;
    eval.range = {g.x_min, g.y_min, -1e9, g.x_max, g.y_max, 1e9};

    Row late("late"), moved("moved");
    int episodes = 0;
    for (const int seed : flags.seeds) {
      cp::SimulatedFrames source(scenario, seed, flags.scan_every);
      ++episodes;
      while (std::optional<cp::CooperativeFrame> frame = source.Next()) {
        if (!frame->history_only) ScoreFrame(*frame, detector, eval, &methods, &late, &moved);
      }
    }
    std::string seeds;
    for (const int seed : flags.seeds) seeds += (seeds.empty() ? "" : ",") + std::to_string(seed);
    std::printf("%s, seeds %s, %d ticks every %d, true poses, no delay; detector %s\n",
                flags.scenario_file.c_str(), seeds.c_str(), flags.frames, flags.scan_every,
                flags.weights.c_str());
    std::printf(
        "boxes only a partner sees (>= 10 of its points, none of the ego's): %d over %d "
        "episodes\n",
        late.boxes, episodes);
    PrintRows(late, moved, methods);
  });
}
