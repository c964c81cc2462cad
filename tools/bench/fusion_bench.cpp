// fusion_bench [--scenario FILE] [--frames N] [--threads T] [--weights FILE] [--early-weights F]
//              [--fusion-weights METHOD=FILE ...] [--memory]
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
};

// The ego's work for `method` on one frame, once the messages are in; appends each message's
// size in bits to `bits`.
void EgoWork(const std::string& method, const BenchFrame& in, const Models& m,
             std::vector<double>* bits) {
  const cp::AgentFrame& ego = in.frame.agents[0];
  std::vector<cp::PlacedDetections> boxes;
  std::vector<cp::PlacedCloud> clouds;
  std::vector<cf::PlacedMap> maps;
  for (std::size_t a = 1; a < 3; ++a) {
    boxes.push_back({in.frame.agents[a].lidar, &in.sent[a - 1].boxes});
    clouds.push_back({in.frame.agents[a].lidar, &in.frame.agents[a].cloud});
    maps.push_back({&in.sent[a - 1].map, in.frame.agents[a].lidar});
  }
  if (method == "none") {
    (void)m.detector->DetectInGroundFrame(in.ego_sample);
  } else if (method == "late") {
    const std::vector<cp::Detection> own = m.detector->DetectInGroundFrame(in.ego_sample);
    (void)cp::LateFusion(ego.lidar, own, boxes, m.detector->config().postprocess);
    for (const auto& p : boxes) bits->push_back(cp::kBitsPerBox * p.boxes->size());
  } else if (method == "early") {
    (void)m.early->DetectInGroundFrame(
        cp::EarlyFusionSample(ego.lidar, ego.cloud, cp::SensorHeight(ego), clouds));
    for (const auto& c : clouds) bits->push_back(cp::kBitsPerPoint * c.cloud->size());
  } else {
    // fcooper-mc's work on delayed maps, as if every sender's box had moved 1 m (10 m/s over
    // 100 ms): the bench's sweeps have no delay.
    std::vector<cf::FeatureMap> moved;
    moved.reserve(maps.size());
    for (std::size_t a = 0; method == "fcooper-mc" && a < maps.size(); ++a) {
      std::vector<cf::ObjectMotion> motions;
      for (const cp::Detection& d : in.sent[a].boxes) {
        motions.push_back({d.box, Eigen::Vector2d(1.0, 0.0)});
      }
      moved.push_back(cf::MoveObjects(*maps[a].map, motions, m.detector->config()));
      maps[a].map = &moved.back();
    }
    const cf::FeatureMap own = cf::EncodeAgent(*m.detector, in.ego_sample, cf::FusesScales(method));
    // An ablation runs on the weights of its method (codiff-base on codiff's).
    const std::string& weights_of = cp::FindCooperativeMethod(method)->trained_for();
    const auto learnt = m.learnt.find(weights_of);
    const cp::Detector& fusing = learnt != m.learnt.end() ? *learnt->second : *m.detector;
    // codiff-latent: the senders' latents, encoded on their computers; the ego warps and
    // decodes them.
    for (std::size_t a = 0; cf::SendsLatent(method) && a < maps.size(); ++a) {
      maps[a].map = &in.latents[a];
    }
    (void)cf::IntermediateFusion(fusing, method, {&own, ego.lidar}, maps);
    for (const auto& map : maps) {
      bits->push_back(static_cast<double>(cf::MessageBits(method, *map.map)));
    }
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

}  // namespace

int main(int argc, char** argv) {
  std::string scenario_file, weights, early_weights;  // "": the shipped ones
  std::map<std::string, std::string> fusion_files;    // method -> weights with its layers
  int frames = 8, threads = 2;
  bool memory = false;
  std::string peak_of;  // internal: this process measures one method's peak memory
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--memory") {
      memory = true;
      continue;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "fusion_bench: %s needs a value (see the usage at the top)\n", argv[i]);
      return 2;
    }
    const char* value = argv[++i];
    if (flag == "--scenario") {
      scenario_file = value;
    } else if (flag == "--weights") {
      weights = value;
    } else if (flag == "--early-weights") {
      early_weights = value;
    } else if (flag == "--frames") {
      frames = std::atoi(value);
    } else if (flag == "--threads") {
      threads = std::atoi(value);
    } else if (flag == "--peak-memory-of") {
      peak_of = value;
    } else if (flag == "--fusion-weights") {
      const std::string entry = value;
      const std::size_t eq = entry.find('=');
      const std::string method = entry.substr(0, eq);
      if (eq == std::string::npos || eq + 1 == entry.size() ||
          (method != "v2vnet" && method != "v2xvit" && method != "codiff")) {
        std::fprintf(stderr,
                     "fusion_bench: --fusion-weights: expected v2vnet|v2xvit|codiff=FILE, got "
                     "'%s'\n",
                     value);
        return 2;
      }
      fusion_files[method] = entry.substr(eq + 1);
    } else {
      std::fprintf(stderr,
                   "fusion_bench: unknown flag %s (expected --scenario, --weights, "
                   "--early-weights, --fusion-weights, --frames, --threads, --memory)\n",
                   argv[i - 1]);
      return 2;
    }
  }
  if (frames < 1 || threads < 1) {
    std::fprintf(stderr, "fusion_bench: --frames and --threads need whole numbers >= 1\n");
    return 2;
  }
  if (peak_of.empty()) {
    codiff::RetainLargeAllocations();
  } else {
    // Measuring memory: every large buffer its own mapping, returned when freed (no dynamic
    // thresholds), so that resident memory follows what the method holds.
    mallopt(M_MMAP_THRESHOLD, 256 * 1024);
    mallopt(M_TRIM_THRESHOLD, 1024 * 1024);
  }
  try {
    namespace tools = codiff::tools;
    if (scenario_file.empty()) scenario_file = tools::ShippedScenario("intersection.yaml");
    if (weights.empty()) weights = tools::ShippedWeights();
    if (early_weights.empty()) early_weights = tools::FindShippedWeights("pointpillars_early.pt");
    if (early_weights.empty()) {
      throw std::runtime_error("no shipped early-fusion weights: pass --early-weights FILE");
    }
    cp::SetDetectorThreads(threads);
    const cp::Detector detector = cf::LoadMethodWeights(weights);
    const cp::Detector early = cf::LoadMethodWeights(early_weights);
    // The shipped weights of the methods with layers of their own (the TCM's time depends on
    // its settings, e.g. residual decoding decodes two latents); without them the detector with
    // those layers as they start (their time does not depend on what they learnt).
    Models models;
    models.detector = &detector, models.early = &early;
    std::map<std::string, std::unique_ptr<cp::Detector>>& learnt = models.learnt;
    for (const char* method : {"v2vnet", "v2xvit", "codiff"}) {
      const std::string shipped =
          fusion_files.count(method)
              ? fusion_files[method]
              : tools::FindShippedWeights(std::string("fusion_") + method + ".pt");
      if (!shipped.empty()) {
        learnt[method] = std::make_unique<cp::Detector>(cf::LoadMethodWeights(shipped));
        std::printf("%s: weights %s\n", method, shipped.c_str());
        continue;
      }
      cp::DetectorConfig config = detector.config();
      config.trained_for = method;
      learnt[method] = std::make_unique<cp::Detector>(config, 1);
      cf::AttachMethodLayers(learnt[method].get());
      learnt[method]->CopyWeightsFrom(detector, weights);
    }
    const std::vector<std::string> methods = BenchMethods();
    if (!peak_of.empty() && std::find(methods.begin(), methods.end(), peak_of) == methods.end()) {
      throw std::runtime_error("--peak-memory-of: no such method " + peak_of);
    }
    auto layer_parameters = [&](const char* method) {
      return static_cast<long long>(learnt[method]->parameter_count() - detector.parameter_count());
    };
    if (peak_of.empty()) {
      std::printf(
          "V2VNet layers: %lld parameters (%d channels at twice the head's stride, %d rounds)\n",
          layer_parameters("v2vnet"), cf::kV2VNetHidden, cf::kV2VNetRounds);
      std::printf(
          "V2X-ViT layers: %lld parameters (width %d at twice the head's stride, %d blocks, %d "
          "heads, windows %d and %d cells)\n",
          layer_parameters("v2xvit"), cf::kV2XViTWidth, cf::kV2XViTLayers, cf::kV2XViTHeads,
          cf::V2XViTWindows()[0], cf::V2XViTWindows()[1]);
      {
        const cp::tcm::TcmLayers tcm = cf::LayersOf(*learnt["codiff"]).tcm;
        auto count = [](const torch::nn::Module& m) {
          long long n = 0;
          for (const torch::Tensor& p : m.parameters()) n += p.numel();
          return n;
        };
        const cp::tcm::TcmConfig& c = tcm->config();
        std::printf(
            "TCM: codec %lld parameters (tau %d: %d -> %d channels), denoiser %lld parameters "
            "(width %d, %s condition, %d slots); %s, %d of %d steps from t_start %d\n",
            count(*tcm->codec()), c.compression_rate, tcm->codec()->channels(),
            tcm->codec()->latent(), count(*tcm->denoiser()), c.width, c.condition.c_str(), c.slots,
            c.sampler.c_str(), c.sampling_steps, c.timesteps, c.start_step);
      }
    }
    codiff::sim::Scenario scenario = codiff::sim::LoadScenario(scenario_file);
    scenario.frames = 10 * frames;
    cp::SimulatedFrames source(scenario, -1, 10);
    // Each frame with 3 agents, and each sender's detector pass on its own computer.
    std::vector<BenchFrame> inputs;
    while (std::optional<cp::CooperativeFrame> frame = source.Next()) {
      if (frame->agents.size() < 3) continue;
      BenchFrame in;
      in.ego_sample = cp::MakeSample(frame->agents[0].cloud, cp::SensorHeight(frame->agents[0]));
      for (std::size_t a = 1; a < 3; ++a) {
        const cp::AgentFrame& agent = frame->agents[a];
        in.sent.push_back(cf::EncodeAndDetect(
            detector, cp::MakeSample(agent.cloud, cp::SensorHeight(agent)), /*scales=*/true));
        in.latents.push_back(cf::LatentMessage(*learnt["codiff"], in.sent.back().map));
      }
      in.frame = std::move(*frame);
      inputs.push_back(std::move(in));
    }
    if (inputs.empty()) {
      throw std::runtime_error(source.Describe() + ": no frame with 3 agents in " +
                               std::to_string(10 * frames) + " ticks");
    }
    if (!peak_of.empty()) {
      // One method alone in this process: its peak above what is loaded and simulated, and
      // above what its first call builds once and keeps (as any run would).
      std::vector<double> bits;
      EgoWork(peak_of, inputs.front(), models, &bits);
      const double base = StatusKib("VmRSS");
      ResetPeakMemory();
      for (const BenchFrame& in : inputs) EgoWork(peak_of, in, models, &bits);
      std::printf("peak_kib %.0f base_kib %.0f\n", StatusKib("VmHWM") - base, base);
      return 0;
    }
    std::printf("fusion_bench: %s, %d threads, ego + 2 senders, %zu frames\n",
                source.Describe().c_str(), threads, inputs.size());
    std::map<std::string, std::vector<double>> ms, bits;
    std::map<std::string, std::vector<double>> stage, sampling;
    for (const BenchFrame& in : inputs) {
      for (const std::string& method : methods) {
        const codiff::Stopwatch w;
        EgoWork(method, in, models, &bits[method]);
        ms[method].push_back(w.Milliseconds());
      }
      const cp::AgentFrame& ego = in.frame.agents[0];
      const cp::DetectorSample& ego_sample = in.ego_sample;
      std::vector<cf::PlacedMap> maps;
      for (std::size_t a = 1; a < 3; ++a) {
        maps.push_back({&in.sent[a - 1].map, in.frame.agents[a].lidar});
      }
      // The feature path's stages.
      torch::NoGradGuard no_grad;
      const cf::FeatureGrid grid = cf::FeatureGrid::OfDetector(detector.config());
      {
        const codiff::Stopwatch w;
        (void)cf::EncodeAgent(detector, ego_sample);
        stage["encode (ego)"].push_back(w.Milliseconds());
      }
      {
        // Part of "encode (ego)": the cells the sweep observed, which every map carries.
        const codiff::Stopwatch w;
        (void)cf::ObservedCells(detector.config(), ego_sample.x, ego_sample.y, ego_sample.z);
        stage["encode (ego): of which observed cells"].push_back(w.Milliseconds());
      }
      const cf::FeatureMap own = cf::EncodeAgent(detector, ego_sample);
      std::vector<cf::AgentMap> agents{{own.impl()->features, torch::ones({1, grid.ny, grid.nx})}};
      const codiff::Stopwatch warp;
      for (const cf::PlacedMap& m : maps) {
        const auto X_e_s =
            codiff::pipeline::calib::Between(codiff::pipeline::calib::FromPlanarPose(ego.lidar),
                                             codiff::pipeline::calib::FromPlanarPose(m.pose));
        const cf::WarpedFeatures wf = cf::WarpToEgo(m.map->impl()->features, X_e_s, grid);
        agents.push_back({wf.features, wf.mask});
      }
      stage["warp (2 senders)"].push_back(warp.Milliseconds());
      torch::Tensor fused[4];
      {
        const codiff::Stopwatch w;
        fused[0] = cf::MaxFusion(agents);
        stage["fuse: max"].push_back(w.Milliseconds());
      }
      {
        const codiff::Stopwatch w;
        fused[1] = cf::AttentionFusion(agents);
        stage["fuse: attention"].push_back(w.Milliseconds());
      }
      {
        const codiff::Stopwatch w;
        fused[2] = cf::FuseAgents("v2vnet", agents, cf::LayersOf(*learnt["v2vnet"]));
        stage["fuse: v2vnet"].push_back(w.Milliseconds());
      }
      {
        const codiff::Stopwatch w;
        fused[3] = cf::FuseAgents("v2xvit", agents, cf::LayersOf(*learnt["v2xvit"]));
        stage["fuse: v2xvit"].push_back(w.Milliseconds());
      }
      {
        const codiff::Stopwatch w;
        (void)cf::FuseAgents("codiff", agents, cf::LayersOf(*learnt["codiff"]));
        stage["fuse: codiff (TCM, 1 step)"].push_back(w.Milliseconds());
      }
      {
        // The denoiser alone, once, and every sampler and step count of the paper's table.
        cp::tcm::TcmLayers tcm = cf::LayersOf(*learnt["codiff"]).tcm;
        std::vector<torch::Tensor> agent_maps, agent_masks;
        for (const cf::AgentMap& a : agents) {
          agent_maps.push_back(a.features), agent_masks.push_back(a.mask);
        }
        // The codec as TcmLayers::Fuse runs it: each agent's map on its own (the condition;
        // the base's latent then starts from their first layers', not a pass of its own);
        // decoding as the weights say (residual: the sample's latent and the base's, each in a
        // pass of its own).
        const codiff::Stopwatch we;
        const cp::tcm::ConditionSlots condition = tcm->MakeCondition(agent_maps, agent_masks);
        stage["TCM encode (agents)"].push_back(we.Milliseconds());
        const codiff::Stopwatch wb;
        const torch::Tensor z = tcm->codec()->Encode(fused[1].unsqueeze(0));
        stage["TCM encode (base, a pass of its own)"].push_back(wb.Milliseconds());
        const codiff::Stopwatch w;
        (void)tcm->denoiser()->forward(z, torch::full({1}, 100, torch::kInt64), condition);
        stage["denoiser call"].push_back(w.Milliseconds());
        // Decoding as the weights say, against residual decoding's two latents in one batch
        // as before (in this libtorch a batch of two costs more than two of one); the two in
        // turn, each first every other frame.
        const bool passes_first = (&in - inputs.data()) % 2 == 0;
        for (int turn = 0; turn < 2; ++turn) {
          const codiff::Stopwatch wd;
          if ((turn == 0) == passes_first) {
            (void)tcm->Decode(z, fused[1].unsqueeze(0), z);
            stage["TCM decode"].push_back(wd.Milliseconds());
          } else {
            const torch::Tensor both = tcm->codec()->Decode(torch::cat({z, z}));
            (void)(both.slice(0, 0, 1) - both.slice(0, 1)).add_(fused[1].unsqueeze(0));
            stage["TCM decode, one batch of two (before)"].push_back(wd.Milliseconds());
          }
        }
        const cp::tcm::TcmConfig trained = tcm->config();
        const torch::Tensor base_weights = cf::AttentionWeights(agents);  // fused[1]'s
        for (const char* sampler : {"ddim", "ddpm"}) {
          for (const int k : {1, 2, 4, 8, 10}) {
            cp::tcm::TcmConfig c = trained;
            c.sampler = sampler, c.sampling_steps = k;
            tcm->SetSampling(c);
            const codiff::Stopwatch ws;
            (void)tcm->Fuse(fused[1], agent_maps, agent_masks, 1, {}, base_weights);
            sampling[std::string(sampler) + " " + std::to_string(k)].push_back(ws.Milliseconds());
          }
        }
        {
          // Without the base's weights: E(base) in a pass of its own, the baseline of its start
          // from the agents' projections; the two in turn, each first every other frame.
          tcm->SetSampling(trained);
          const bool projections_first = (&in - inputs.data()) % 2 == 1;
          for (int turn = 0; turn < 2; ++turn) {
            const bool projections = (turn == 0) == projections_first;
            const codiff::Stopwatch ws;
            (void)tcm->Fuse(fused[1], agent_maps, agent_masks, 1, {},
                            projections ? base_weights : torch::Tensor());
            stage[projections ? "TCM fuse, base from the projections"
                              : "TCM fuse, base encoded on its own (before)"]
                .push_back(ws.Milliseconds());
          }
        }
        tcm->SetSampling(trained);
      }
      cp::net::HeadOutput out;
      {
        const codiff::Stopwatch w;
        out = cp::net::Heads(detector, fused[1].unsqueeze(0));
        stage["heads"].push_back(w.Milliseconds());
      }
      {
        const codiff::Stopwatch w;
        (void)cp::net::DecodeDetections(detector.config(), out);
        stage["decode (peaks, NMS)"].push_back(w.Milliseconds());
      }
    }
    const double late = Median(ms["late"]);
    std::printf("%-13s %10s %8s %12s\n", "method", "ms/frame", "vs late", "Mbit/message");
    for (const cp::MethodInfo& m : cp::CooperativeMethods()) {
      if (!ms.count(m.name)) continue;
      std::vector<double> b = bits[m.name];
      double mean = 0;
      for (double x : b) mean += x;
      mean = b.empty() ? 0 : mean / b.size() / 1e6;
      std::printf("%-13s %10.1f %8.2f %12.3f\n", m.name.c_str(), Median(ms[m.name]),
                  Median(ms[m.name]) / late, mean);
    }
    std::printf("feature path stages (median ms):\n");
    for (const auto& [name, v] : stage) std::printf("  %-44s %8.1f\n", name.c_str(), Median(v));
    std::printf("TCM sampling (median ms per ego-frame: codec, k denoiser calls, decoder):\n");
    for (const char* sampler : {"ddim", "ddpm"}) {
      std::printf("  %-5s", sampler);
      for (const int k : {1, 2, 4, 8, 10}) {
        std::printf("  k=%-2d %7.1f", k,
                    Median(sampling[std::string(sampler) + " " + std::to_string(k)]));
      }
      std::printf("\n");
    }
    std::printf(
        "(none: the ego's detector pass; late: that and one NMS over the placed boxes; early: one "
        "pass of the early-fusion weights over the merged sweeps; the feature methods: the ego's "
        "encoder, warping, fusion, heads and decoding; fcooper-mc also moves every sender box 1 m "
        "on "
        "its map first)\n");
    if (memory) {
      // Each method in a process of its own, so that no method's buffers count for another.
      std::map<std::string, double> peak_mib;
      double base_mib = 0;
      for (const std::string& method : methods) {
        std::vector<std::string> command{"/proc/self/exe",
                                         "--scenario",
                                         scenario_file,
                                         "--weights",
                                         weights,
                                         "--early-weights",
                                         early_weights,
                                         "--frames",
                                         std::to_string(frames),
                                         "--threads",
                                         std::to_string(threads),
                                         "--peak-memory-of",
                                         method};
        for (const auto& [m, file] : fusion_files) {
          command.insert(command.end(), {"--fusion-weights", m + "=" + file});
        }
        const codiff::ProcessResult r = codiff::RunProcess(command);
        const std::size_t at = r.output.rfind("peak_kib ");
        double peak = 0, base = 0;
        if (r.exit_code != 0 || at == std::string::npos ||
            std::sscanf(r.output.c_str() + at, "peak_kib %lf base_kib %lf", &peak, &base) != 2) {
          throw std::runtime_error("peak memory of " + method + ": " + r.output);
        }
        peak_mib[method] = peak / 1024, base_mib = std::max(base_mib, base / 1024);
      }
      std::printf(
          "peak memory of the ego's work per method (MiB above the loaded models and %zu frames, "
          "at most %.0f MiB; each method in its own process):\n",
          inputs.size(), base_mib);
      std::printf("%-11s %8s %11s\n", "method", "MiB", "vs fcooper");
      for (const std::string& method : methods) {
        std::printf("%-11s %8.1f %11.2f\n", method.c_str(), peak_mib[method],
                    peak_mib[method] / std::max(peak_mib["fcooper"], 1e-9));
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fusion_bench: %s\n", e.what());
    return 1;
  }
}
