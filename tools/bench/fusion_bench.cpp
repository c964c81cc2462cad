// fusion_bench [--scenario FILE] [--frames N] [--threads T] [--weights FILE] [--early-weights F]
//              [--fusion-weights METHOD=FILE ...] [--memory] [--help]
// The ego's work per frame for each cooperative method with 3 agents (the ego and two senders),
// on real sweeps of a scenario with true poses: what the ego computes once the senders'
// messages are in (each sender's own detector pass, and codiff-latent's encoding of its map
// into the latent it sends, run on the sender's computer and are not counted). Ratios against
// late fusion measured in the same run; then the feature path split into its stages (warp per
// sender, fusion, heads, decoding), and the message sizes. The shipped weights and scenario are
// found as the codiff CLI finds them (tools/shipped.h);
// --fusion-weights replaces the shipped weights of v2vnet, v2xvit or codiff (a TCM of
// models/ablations/, say: the TCM's time depends on its rate and decoding).
// --memory: also each method's peak memory, each in a process of its own (a method's peak is
// the process's high-water mark of resident memory while only it runs, above what the loaded
// models and the frames already hold), with ratios against fcooper's.
#include <malloc.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/cooperative/fusion.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/detector/detector.h"
#include "pipeline/detector/network.h"
#include "pipeline/frame_source.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/fusion/feature_map_impl.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/fusion/warp.h"
#include "sim/base/memory.h"
#include "sim/base/process.h"
#include "sim/base/stopwatch.h"
#include "sim/scenario.h"
#include "tools/flags.h"
#include "tools/shipped.h"

namespace {

namespace cp = codiff::pipeline;
namespace cf = codiff::pipeline::fusion;

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// One frame's inputs: the sweeps, the ego's detector sample, and what the two senders computed
// on their own computers (their boxes and maps).
struct BenchFrame {
  cp::CooperativeFrame frame;
  cp::DetectorSample ego_sample;
  std::vector<cf::EncodedAgent> sent;   ///< agents 1 and 2
  std::vector<cf::FeatureMap> latents;  ///< what they send codiff-latent: their maps' latents
};

struct Models {
  const cp::Detector* detector = nullptr;
  const cp::Detector* early = nullptr;
  std::map<std::string, std::unique_ptr<cp::Detector>> learnt;  ///< learnt layers, as they start
  /// The TCM of codiff's weights.
  cp::tcm::TcmLayers tcm() const { return cf::LayersOf(*learnt.at("codiff")).tcm; }
};

struct Flags {
  std::string scenario, weights, early_weights;     // "": the shipped ones
  std::map<std::string, std::string> fusion_files;  // method -> weights with its layers
  int frames = 8, threads = 2;
  bool memory = false;
  std::string peak_of;  // internal: this process measures one method's peak memory
};

// The senders' boxes, sweeps and maps as the ego places them.
struct Placed {
  std::vector<cp::PlacedDetections> boxes;
  std::vector<cp::PlacedCloud> clouds;
  std::vector<cf::PlacedMap> maps;
};

Placed PlaceSenders(const BenchFrame& in) {
  Placed placed;
  for (std::size_t a = 1; a < 3; ++a) {
    placed.boxes.push_back({in.frame.agents[a].lidar, &in.sent[a - 1].boxes});
    placed.clouds.push_back({in.frame.agents[a].lidar, &in.frame.agents[a].cloud});
    placed.maps.push_back({&in.sent[a - 1].map, in.frame.agents[a].lidar});
  }
  return placed;
}

// Late fusion: the ego's detections and one NMS over the placed boxes.
void LateWork(const BenchFrame& in, const Models& m, std::vector<double>* bits) {
  const Placed placed = PlaceSenders(in);
  const std::vector<cp::Detection> own = m.detector->DetectInGroundFrame(in.ego_sample);
  (void)cp::LateFusion(in.frame.agents[0].lidar, own, placed.boxes,
                       m.detector->config().postprocess);
  for (const auto& p : placed.boxes) bits->push_back(cp::kBitsPerBox * p.boxes->size());
}

// Early fusion: one pass of the early-fusion weights over the merged sweeps.
void EarlyWork(const BenchFrame& in, const Models& m, std::vector<double>* bits) {
  const Placed placed = PlaceSenders(in);
  const cp::AgentFrame& ego = in.frame.agents[0];
  (void)m.early->DetectInGroundFrame(
      cp::EarlyFusionSample(ego.lidar, ego.cloud, cp::SensorHeight(ego), placed.clouds));
  for (const auto& c : placed.clouds) bits->push_back(cp::kBitsPerPoint * c.cloud->size());
}

// A motion-compensating method's work on delayed maps, as if every sender's box had moved 1 m
// (10 m/s over 100 ms): the bench's sweeps have no delay. Points `maps` at the moved ones.
void MoveSenderObjects(const BenchFrame& in, const Models& m, std::vector<cf::FeatureMap>* moved,
                       std::vector<cf::PlacedMap>* maps) {
  moved->reserve(maps->size());
  for (std::size_t a = 0; a < maps->size(); ++a) {
    std::vector<cf::ObjectMotion> motions;
    for (const cp::Detection& d : in.sent[a].boxes) {
      motions.push_back({d.box, Eigen::Vector2d(1.0, 0.0)});
    }
    moved->push_back(cf::MoveObjects(*(*maps)[a].map, motions, m.detector->config()));
    (*maps)[a].map = &moved->back();
  }
}

// A feature method: the ego's encoder, warping, fusion, heads and decoding.
void FeatureWork(const cp::MethodInfo& method, const BenchFrame& in, const Models& m,
                 std::vector<double>* bits) {
  std::vector<cf::PlacedMap> maps = PlaceSenders(in).maps;
  std::vector<cf::FeatureMap> moved;
  if (method.compensates_motion) MoveSenderObjects(in, m, &moved, &maps);
  const cf::FeatureMap own =
      cf::EncodeAgent(*m.detector, in.ego_sample, cf::FusesScales(method.name));
  // An ablation runs on the weights of its method (codiff-base on codiff's).
  const auto learnt = m.learnt.find(method.trained_for());
  const cp::Detector& fusing = learnt != m.learnt.end() ? *learnt->second : *m.detector;
  // codiff-latent: the senders' latents, encoded on their computers; the ego warps and
  // decodes them.
  for (std::size_t a = 0; cf::SendsLatent(method.name) && a < maps.size(); ++a) {
    maps[a].map = &in.latents[a];
  }
  (void)cf::IntermediateFusion(fusing, method.name, {&own, in.frame.agents[0].lidar}, maps);
  for (const auto& map : maps) {
    bits->push_back(static_cast<double>(cf::MessageBits(method.name, *map.map)));
  }
}

// The ego's work for `method` on one frame, once the messages are in; appends each message's
// size in bits to `bits`.
void EgoWork(const std::string& method, const BenchFrame& in, const Models& m,
             std::vector<double>* bits) {
  const cp::MethodInfo& info = *cp::FindCooperativeMethod(method);
  switch (info.message) {
    case cp::MessageKind::kNothing:
      (void)m.detector->DetectInGroundFrame(in.ego_sample);
      return;
    case cp::MessageKind::kBoxes:
      return LateWork(in, m, bits);
    case cp::MessageKind::kPoints:
      return EarlyWork(in, m, bits);
    case cp::MessageKind::kFeatures:
      return FeatureWork(info, in, m, bits);
  }
}

// The methods the bench times, in the registry's order.
std::vector<std::string> BenchMethods() {
  std::vector<std::string> names{"none", "late", "early"};
  for (const std::string& method : cf::IntermediateMethods()) names.push_back(method);
  std::vector<std::string> ordered;
  for (const cp::MethodInfo& m : cp::CooperativeMethods()) {
    if (std::find(names.begin(), names.end(), m.name) != names.end()) ordered.push_back(m.name);
  }
  return ordered;
}

// The methods with learnt layers of their own (not an ablation on another's), in the registry's
// order: v2vnet, v2xvit, codiff.
std::vector<std::string> OwnLayerMethods() {
  std::vector<std::string> names;
  for (const cp::MethodInfo& m : cp::CooperativeMethods()) {
    if (m.learnt && m.weights_of.empty()) names.push_back(m.name);
  }
  return names;
}

// --fusion-weights METHOD=FILE, METHOD one of OwnLayerMethods().
CLI::Validator FusionWeightsEntry() {
  return CLI::Validator(
      [](std::string& entry) -> std::string {
        const std::vector<std::string> methods = OwnLayerMethods();
        const std::size_t eq = entry.find('=');
        const std::string method = entry.substr(0, eq);
        if (eq != std::string::npos && eq + 1 < entry.size() &&
            std::find(methods.begin(), methods.end(), method) != methods.end()) {
          return "";
        }
        std::string expected;
        for (const std::string& m : methods) expected += (expected.empty() ? "" : "|") + m;
        return "expected " + expected + "=FILE, got '" + entry + "'";
      },
      "METHOD=FILE");
}

void AddFlags(CLI::App* app, Flags* flags) {
  using codiff::tools::IntAtLeast;
  app->add_option("--scenario", flags->scenario,
                  "scenario YAML (default the shipped intersection)");
  app->add_option("--frames", flags->frames,
                  "10 N ticks are simulated and every 10th tick with 3 agents timed (default 8)")
      ->check(IntAtLeast(1));
  app->add_option("--threads", flags->threads, "libtorch threads (default 2)")
      ->check(IntAtLeast(1));
  app->add_option("--weights", flags->weights, "detector weights (default the shipped ones)");
  app->add_option("--early-weights", flags->early_weights,
                  "early-fusion weights (default the shipped pointpillars_early.pt)");
  std::map<std::string, std::string>* files = &flags->fusion_files;
  app->add_option_function<std::vector<std::string>>(
         "--fusion-weights",
         [files](const std::vector<std::string>& entries) {
           for (const std::string& e : entries)
             (*files)[e.substr(0, e.find('='))] = e.substr(e.find('=') + 1);
         },
         "METHOD=FILE: replaces the shipped weights of v2vnet, v2xvit or codiff (a TCM of "
         "models/ablations/, say: the TCM's time depends on its rate and decoding); may repeat")
      ->check(FusionWeightsEntry());
  app->add_flag("--memory", flags->memory,
                "also each method's peak memory, each in a process of its own (above what the "
                "loaded models and the frames hold), with ratios against fcooper's");
  app->add_option("--peak-memory-of", flags->peak_of)->group("");  // internal: see --memory
}

// The allocator's settings: large buffers kept for reuse, or, measuring memory, every large
// buffer its own mapping, returned when freed (no dynamic thresholds), so that resident memory
// follows what the method holds.
void SetAllocation(bool measuring_memory) {
  if (!measuring_memory) {
    codiff::RetainLargeAllocations();
  } else {
    mallopt(M_MMAP_THRESHOLD, 256 * 1024);
    mallopt(M_TRIM_THRESHOLD, 1024 * 1024);
  }
}

// Fills in the shipped scenario and weights where no flag named them.
void FindShippedFiles(Flags* flags) {
  namespace tools = codiff::tools;
  if (flags->scenario.empty()) flags->scenario = tools::ShippedScenario("intersection.yaml");
  if (flags->weights.empty()) flags->weights = tools::ShippedWeights();
  if (flags->early_weights.empty()) {
    flags->early_weights = tools::FindShippedWeights("pointpillars_early.pt");
  }
  if (flags->early_weights.empty()) {
    throw std::runtime_error("no shipped early-fusion weights: pass --early-weights FILE");
  }
}

// The weights of `method`, one with layers of its own: --fusion-weights' or the shipped ones
// (the TCM's time depends on its settings, e.g. residual decoding decodes two latents); without
// them the detector with those layers as they start (their time does not depend on what they
// learnt).
std::unique_ptr<cp::Detector> LearntWeights(const Flags& flags, const std::string& method,
                                            const cp::Detector& detector) {
  const auto given = flags.fusion_files.find(method);
  const std::string shipped = given != flags.fusion_files.end()
                                  ? given->second
                                  : codiff::tools::FindShippedWeights("fusion_" + method + ".pt");
  if (!shipped.empty()) {
    std::printf("%s: weights %s\n", method.c_str(), shipped.c_str());
    return std::make_unique<cp::Detector>(cf::LoadMethodWeights(shipped));
  }
  cp::DetectorConfig config = detector.config();
  config.trained_for = method;
  auto learnt = std::make_unique<cp::Detector>(config, 1);
  cf::AttachMethodLayers(learnt.get());
  learnt->CopyWeightsFrom(detector, flags.weights);
  return learnt;
}

long long ParameterCount(const torch::nn::Module& m) {
  long long n = 0;
  for (const torch::Tensor& p : m.parameters()) n += p.numel();
  return n;
}

// The sizes of the learnt layers: V2VNet's, V2X-ViT's and the TCM's.
void PrintLayerSizes(const Models& models) {
  auto layer_parameters = [&](const char* method) {
    return static_cast<long long>(models.learnt.at(method)->parameter_count() -
                                  models.detector->parameter_count());
  };
  std::printf(
      "V2VNet layers: %lld parameters (%d channels at twice the head's stride, %d rounds)\n",
      layer_parameters("v2vnet"), cf::kV2VNetHidden, cf::kV2VNetRounds);
  std::printf(
      "V2X-ViT layers: %lld parameters (width %d at twice the head's stride, %d blocks, %d "
      "heads, windows %d and %d cells)\n",
      layer_parameters("v2xvit"), cf::kV2XViTWidth, cf::kV2XViTLayers, cf::kV2XViTHeads,
      cf::V2XViTWindows()[0], cf::V2XViTWindows()[1]);
  const cp::tcm::TcmLayers tcm = models.tcm();
  const cp::tcm::TcmConfig& c = tcm->config();
  std::printf(
      "TCM: codec %lld parameters (tau %d: %d -> %d channels), denoiser %lld parameters "
      "(width %d, %s condition, %d slots); %s, %d of %d steps from t_start %d\n",
      ParameterCount(*tcm->codec()), c.compression_rate, tcm->codec()->channels(),
      tcm->codec()->latent(), ParameterCount(*tcm->denoiser()), c.width, c.condition.c_str(),
      c.slots, c.sampler.c_str(), c.sampling_steps, c.timesteps, c.start_step);
}

// Each frame of `source` with 3 agents, and each sender's detector pass (and codiff-latent
// encoding) on its own computer.
std::vector<BenchFrame> SenderInputs(cp::SimulatedFrames* source, const Models& models) {
  std::vector<BenchFrame> inputs;
  while (std::optional<cp::CooperativeFrame> frame = source->Next()) {
    if (frame->agents.size() < 3) continue;
    BenchFrame in;
    in.ego_sample = cp::MakeSample(frame->agents[0].cloud, cp::SensorHeight(frame->agents[0]));
    for (std::size_t a = 1; a < 3; ++a) {
      const cp::AgentFrame& agent = frame->agents[a];
      in.sent.push_back(cf::EncodeAndDetect(*models.detector,
                                            cp::MakeSample(agent.cloud, cp::SensorHeight(agent)),
                                            /*scales=*/true));
      in.latents.push_back(cf::LatentMessage(*models.learnt.at("codiff"), in.sent.back().map));
    }
    in.frame = std::move(*frame);
    inputs.push_back(std::move(in));
  }
  return inputs;
}

// A field of /proc/self/status in KiB (VmRSS, VmHWM).
double StatusKib(const char* field) {
  std::ifstream status("/proc/self/status");
  std::string line;
  const std::string prefix = std::string(field) + ":";
  while (std::getline(status, line)) {
    if (line.rfind(prefix, 0) == 0) return std::atof(line.c_str() + prefix.size());
  }
  throw std::runtime_error(std::string("/proc/self/status has no ") + field);
}

// Starts the high-water mark of resident memory afresh at the current resident size (Linux:
// writing 5 to /proc/self/clear_refs).
void ResetPeakMemory() {
  std::ofstream clear("/proc/self/clear_refs");
  clear << "5";
  clear.flush();
  if (!clear) throw std::runtime_error("cannot reset the peak RSS (/proc/self/clear_refs)");
}

// One method alone in this process: prints its peak above what is loaded and simulated, and
// above what its first call builds once and keeps (as any run would).
void PrintPeakOf(const std::string& method, const std::vector<BenchFrame>& inputs,
                 const Models& models) {
  std::vector<double> bits;
  EgoWork(method, inputs.front(), models, &bits);
  const double base = StatusKib("VmRSS");
  ResetPeakMemory();
  for (const BenchFrame& in : inputs) EgoWork(method, in, models, &bits);
  std::printf("peak_kib %.0f base_kib %.0f\n", StatusKib("VmHWM") - base, base);
}

// What the bench measures, by method, by stage and by sampler and step count.
struct Timings {
  std::map<std::string, std::vector<double>> ms, bits;  ///< per method: ms per frame, message bits
  std::map<std::string, std::vector<double>> stage, sampling;  ///< ms per stage, per "ddim 4"
};

// Runs `work` and appends its milliseconds to `times`.
template <class Work>
void Time(std::vector<double>* times, Work&& work) {
  const codiff::Stopwatch w;
  work();
  times->push_back(w.Milliseconds());
}

// The ego's map and the senders' maps warped into its frame (timed as "warp (2 senders)"), as
// the fusions take them.
std::vector<cf::AgentMap> EgoAndWarpedMaps(const BenchFrame& in, const cp::Detector& detector,
                                           Timings* t) {
  const cf::FeatureGrid grid = cf::FeatureGrid::OfDetector(detector.config());
  const cp::AgentFrame& ego = in.frame.agents[0];
  const cf::FeatureMap own = cf::EncodeAgent(detector, in.ego_sample);
  std::vector<cf::AgentMap> agents{{own.impl()->features, torch::ones({1, grid.ny, grid.nx})}};
  const std::vector<cf::PlacedMap> maps = PlaceSenders(in).maps;
  Time(&t->stage["warp (2 senders)"], [&] {
    namespace calib = codiff::pipeline::calib;
    for (const cf::PlacedMap& m : maps) {
      const auto X_e_s =
          calib::Between(calib::FromPlanarPose(ego.lidar), calib::FromPlanarPose(m.pose));
      const cf::WarpedFeatures wf = cf::WarpToEgo(m.map->impl()->features, X_e_s, grid);
      agents.push_back({wf.features, wf.mask});
    }
  });
  return agents;
}

// Each fusion of `agents` on its own; returns AttFuse's map.
torch::Tensor TimeFusions(const std::vector<cf::AgentMap>& agents, const Models& models,
                          Timings* t) {
  torch::Tensor max, attention, v2vnet, v2xvit;
  Time(&t->stage["fuse: max"], [&] { max = cf::MaxFusion(agents); });
  Time(&t->stage["fuse: attention"], [&] { attention = cf::AttentionFusion(agents); });
  Time(&t->stage["fuse: v2vnet"], [&] {
    v2vnet = cf::FuseAgents("v2vnet", agents, cf::LayersOf(*models.learnt.at("v2vnet")));
  });
  Time(&t->stage["fuse: v2xvit"], [&] {
    v2xvit = cf::FuseAgents("v2xvit", agents, cf::LayersOf(*models.learnt.at("v2xvit")));
  });
  Time(&t->stage["fuse: codiff (TCM, 1 step)"],
       [&] { (void)cf::FuseAgents("codiff", agents, cf::LayersOf(*models.learnt.at("codiff"))); });
  return attention;
}

// The agents' maps and masks as the TCM takes them.
struct TcmInputs {
  torch::Tensor base;  ///< AttFuse's map [C, ny, nx]
  std::vector<torch::Tensor> maps, masks;
};

// Decoding as the weights say, against residual decoding's two latents in one batch as before
// (in this libtorch a batch of two costs more than two of one); the two in turn, the first
// first when `passes_first`.
void TimeDecodes(cp::tcm::TcmLayers tcm, const torch::Tensor& z, const torch::Tensor& base,
                 bool passes_first, Timings* t) {
  for (int turn = 0; turn < 2; ++turn) {
    const codiff::Stopwatch wd;
    if ((turn == 0) == passes_first) {
      (void)tcm->Decode(z, base.unsqueeze(0), z);
      t->stage["TCM decode"].push_back(wd.Milliseconds());
    } else {
      const torch::Tensor both = tcm->codec()->Decode(torch::cat({z, z}));
      (void)(both.slice(0, 0, 1) - both.slice(0, 1)).add_(base.unsqueeze(0));
      t->stage["TCM decode, one batch of two (before)"].push_back(wd.Milliseconds());
    }
  }
}

// The codec as TcmLayers::Fuse runs it: each agent's map on its own (the condition; the base's
// latent then starts from their first layers', not a pass of its own); the denoiser alone,
// once; decoding as the weights say (residual: the sample's latent and the base's, each in a
// pass of its own).
void TimeTcmParts(cp::tcm::TcmLayers tcm, const TcmInputs& in, bool passes_first, Timings* t) {
  cp::tcm::ConditionSlots condition;
  Time(&t->stage["TCM encode (agents)"],
       [&] { condition = tcm->MakeCondition(in.maps, in.masks); });
  torch::Tensor z;
  Time(&t->stage["TCM encode (base, a pass of its own)"],
       [&] { z = tcm->codec()->Encode(in.base.unsqueeze(0)); });
  Time(&t->stage["denoiser call"],
       [&] { (void)tcm->denoiser()->forward(z, torch::full({1}, 100, torch::kInt64), condition); });
  TimeDecodes(tcm, z, in.base, passes_first, t);
}

// Every sampler and step count of the paper's table; the TCM's sampling is left as trained.
void TimeSamplers(cp::tcm::TcmLayers tcm, const TcmInputs& in, const torch::Tensor& base_weights,
                  Timings* t) {
  const cp::tcm::TcmConfig trained = tcm->config();
  for (const char* sampler : {"ddim", "ddpm"}) {
    for (const int k : {1, 2, 4, 8, 10}) {
      cp::tcm::TcmConfig c = trained;
      c.sampler = sampler, c.sampling_steps = k;
      tcm->SetSampling(c);
      Time(&t->sampling[std::string(sampler) + " " + std::to_string(k)],
           [&] { (void)tcm->Fuse(in.base, in.maps, in.masks, 1, {}, base_weights); });
    }
  }
  tcm->SetSampling(trained);
}

// Without the base's weights: E(base) in a pass of its own, the baseline of its start from the
// agents' projections; the two in turn, the projections first when `projections_first`.
void TimeBaseStart(cp::tcm::TcmLayers tcm, const TcmInputs& in, const torch::Tensor& base_weights,
                   bool projections_first, Timings* t) {
  for (int turn = 0; turn < 2; ++turn) {
    const bool projections = (turn == 0) == projections_first;
    Time(&t->stage[projections ? "TCM fuse, base from the projections"
                               : "TCM fuse, base encoded on its own (before)"],
         [&] {
           (void)tcm->Fuse(in.base, in.maps, in.masks, 1, {},
                           projections ? base_weights : torch::Tensor());
         });
  }
}

// The TCM's parts, its samplers and its base's start on `agents`, AttFuse's map `attention`
// their base; the alternating orders start one way on even frames and the other on odd ones.
void TimeTcm(const Models& models, const std::vector<cf::AgentMap>& agents,
             const torch::Tensor& attention, bool even_frame, Timings* t) {
  cp::tcm::TcmLayers tcm = models.tcm();
  TcmInputs in{attention, {}, {}};
  for (const cf::AgentMap& a : agents) in.maps.push_back(a.features), in.masks.push_back(a.mask);
  TimeTcmParts(tcm, in, /*passes_first=*/even_frame, t);
  const cp::tcm::TcmConfig trained = tcm->config();
  const torch::Tensor base_weights = cf::AttentionWeights(agents);  // attention's
  TimeSamplers(tcm, in, base_weights, t);
  TimeBaseStart(tcm, in, base_weights, /*projections_first=*/!even_frame, t);
  tcm->SetSampling(trained);
}

// The feature path's stages on one frame: encoding, warping, each fusion, the TCM, the heads and
// decoding.
void TimeStages(const BenchFrame& in, bool even_frame, const Models& models, Timings* t) {
  const cp::Detector& detector = *models.detector;
  const cp::DetectorSample& ego_sample = in.ego_sample;
  torch::NoGradGuard no_grad;
  Time(&t->stage["encode (ego)"], [&] { (void)cf::EncodeAgent(detector, ego_sample); });
  // Part of "encode (ego)": the cells the sweep observed, which every map carries.
  Time(&t->stage["encode (ego): of which observed cells"], [&] {
    (void)cf::ObservedCells(detector.config(), ego_sample.x, ego_sample.y, ego_sample.z);
  });
  const std::vector<cf::AgentMap> agents = EgoAndWarpedMaps(in, detector, t);
  const torch::Tensor attention = TimeFusions(agents, models, t);
  TimeTcm(models, agents, attention, even_frame, t);
  cp::net::HeadOutput out;
  Time(&t->stage["heads"], [&] { out = cp::net::Heads(detector, attention.unsqueeze(0)); });
  Time(&t->stage["decode (peaks, NMS)"],
       [&] { (void)cp::net::DecodeDetections(detector.config(), out); });
}

// Every method's work and the feature path's stages on every frame.
Timings TimeAll(const std::vector<BenchFrame>& inputs, const std::vector<std::string>& methods,
                const Models& models) {
  Timings t;
  for (std::size_t f = 0; f < inputs.size(); ++f) {
    for (const std::string& method : methods) {
      Time(&t.ms[method], [&] { EgoWork(method, inputs[f], models, &t.bits[method]); });
    }
    TimeStages(inputs[f], f % 2 == 0, models, &t);
  }
  return t;
}

// The methods' table (ms per frame against late's, Mbit per message) and the stages'.
void PrintTimings(Timings& t) {
  const double late = Median(t.ms["late"]);
  std::printf("%-13s %10s %8s %12s\n", "method", "ms/frame", "vs late", "Mbit/message");
  for (const cp::MethodInfo& m : cp::CooperativeMethods()) {
    if (!t.ms.count(m.name)) continue;
    const std::vector<double>& b = t.bits[m.name];
    double mean = 0;
    for (double x : b) mean += x;
    mean = b.empty() ? 0 : mean / b.size() / 1e6;
    std::printf("%-13s %10.1f %8.2f %12.3f\n", m.name.c_str(), Median(t.ms[m.name]),
                Median(t.ms[m.name]) / late, mean);
  }
  std::printf("feature path stages (median ms):\n");
  for (const auto& [name, v] : t.stage) std::printf("  %-44s %8.1f\n", name.c_str(), Median(v));
  std::printf("TCM sampling (median ms per ego-frame: codec, k denoiser calls, decoder):\n");
  for (const char* sampler : {"ddim", "ddpm"}) {
    std::printf("  %-5s", sampler);
    for (const int k : {1, 2, 4, 8, 10}) {
      std::printf("  k=%-2d %7.1f", k,
                  Median(t.sampling[std::string(sampler) + " " + std::to_string(k)]));
    }
    std::printf("\n");
  }
  std::printf(
      "(none: the ego's detector pass; late: that and one NMS over the placed boxes; early: one "
      "pass of the early-fusion weights over the merged sweeps; the feature methods: the ego's "
      "encoder, warping, fusion, heads and decoding; fcooper-mc also moves every sender box 1 m "
      "on its map first)\n");
}

// `method`'s peak memory and the base it is above, in KiB, measured by this program run on the
// same flags in a process of its own (so that no method's buffers count for another).
std::pair<double, double> PeakKib(const Flags& flags, const std::string& method) {
  std::vector<std::string> command{"/proc/self/exe",
                                   "--scenario",
                                   flags.scenario,
                                   "--weights",
                                   flags.weights,
                                   "--early-weights",
                                   flags.early_weights,
                                   "--frames",
                                   std::to_string(flags.frames),
                                   "--threads",
                                   std::to_string(flags.threads),
                                   "--peak-memory-of",
                                   method};
  for (const auto& [m, file] : flags.fusion_files) {
    command.insert(command.end(), {"--fusion-weights", m + "=" + file});
  }
  const codiff::ProcessResult r = codiff::RunProcess(command);
  const std::size_t at = r.output.rfind("peak_kib ");
  double peak = 0, base = 0;
  if (r.exit_code != 0 || at == std::string::npos ||
      std::sscanf(r.output.c_str() + at, "peak_kib %lf base_kib %lf", &peak, &base) != 2) {
    throw std::runtime_error("peak memory of " + method + ": " + r.output);
  }
  return {peak, base};
}

// Each method's peak memory, each in a process of its own, with ratios against fcooper's.
void PrintPeakMemory(const Flags& flags, const std::vector<std::string>& methods,
                     std::size_t frames) {
  std::map<std::string, double> peak_mib;
  double base_mib = 0;
  for (const std::string& method : methods) {
    const auto [peak, base] = PeakKib(flags, method);
    peak_mib[method] = peak / 1024, base_mib = std::max(base_mib, base / 1024);
  }
  std::printf(
      "peak memory of the ego's work per method (MiB above the loaded models and %zu frames, "
      "at most %.0f MiB; each method in its own process):\n",
      frames, base_mib);
  std::printf("%-11s %8s %11s\n", "method", "MiB", "vs fcooper");
  for (const std::string& method : methods) {
    std::printf("%-11s %8.1f %11.2f\n", method.c_str(), peak_mib[method],
                peak_mib[method] / std::max(peak_mib["fcooper"], 1e-9));
  }
}

// Loads the models, simulates the frames and prints the measurements (or, with --peak-memory-of,
// one method's peak memory).
void Run(Flags flags) {
  FindShippedFiles(&flags);
  cp::SetDetectorThreads(flags.threads);
  const cp::Detector detector = cf::LoadMethodWeights(flags.weights);
  const cp::Detector early = cf::LoadMethodWeights(flags.early_weights);
  Models models;
  models.detector = &detector, models.early = &early;
  for (const std::string& method : OwnLayerMethods()) {
    models.learnt[method] = LearntWeights(flags, method, detector);
  }
  const std::vector<std::string> methods = BenchMethods();
  const bool peak = !flags.peak_of.empty();
  if (peak && std::find(methods.begin(), methods.end(), flags.peak_of) == methods.end()) {
    throw std::runtime_error("--peak-memory-of: no such method " + flags.peak_of);
  }
  if (!peak) PrintLayerSizes(models);
  codiff::sim::Scenario scenario = codiff::sim::LoadScenario(flags.scenario);
  scenario.frames = 10 * flags.frames;
  cp::SimulatedFrames source(scenario, -1, 10);
  const std::vector<BenchFrame> inputs = SenderInputs(&source, models);
  if (inputs.empty()) {
    throw std::runtime_error(source.Describe() + ": no frame with 3 agents in " +
                             std::to_string(10 * flags.frames) + " ticks");
  }
  if (peak) return PrintPeakOf(flags.peak_of, inputs, models);
  std::printf("fusion_bench: %s, %d threads, ego + 2 senders, %zu frames\n",
              source.Describe().c_str(), flags.threads, inputs.size());
  Timings timings = TimeAll(inputs, methods, models);
  PrintTimings(timings);
  if (flags.memory) PrintPeakMemory(flags, methods, inputs.size());
}

}  // namespace

int main(int argc, char** argv) {
  Flags flags;
  CLI::App app(
      "The ego's work per frame for each cooperative method with 3 agents (the ego and two "
      "senders), on real sweeps of a scenario with true poses, once the senders' messages are in "
      "(the senders' own detector passes, and codiff-latent's encoding, are not counted). Ratios "
      "against late fusion measured in the same run; then the feature path split into its stages "
      "(warp per sender, fusion, heads, decoding), and the message sizes. The shipped weights and "
      "scenario are found as the codiff CLI finds them.",
      "fusion_bench");
  AddFlags(&app, &flags);
  return codiff::tools::RunBench(app, argc, argv, [&] {
    SetAllocation(/*measuring_memory=*/!flags.peak_of.empty());
    Run(flags);
  });
}
