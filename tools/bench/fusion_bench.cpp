// fusion_bench [--scenario FILE] [--frames N] [--threads T] [--weights FILE] [--early-weights F]
// The ego's work per frame for each cooperative method with 3 agents (the ego and two senders),
// on real sweeps of a scenario with true poses: what the ego computes once the senders'
// messages are in (each sender's own detector pass runs on its own computer and is not
// counted). Ratios against late fusion measured in the same run; then the feature path split
// into its stages (warp per sender, fusion, heads, decoding), and the message sizes.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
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
#include "sim/memory.h"
#include "sim/scenario.h"
#include "sim/stopwatch.h"

namespace {

namespace cp = codiff::pipeline;
namespace cf = codiff::pipeline::fusion;

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  std::string scenario_file = std::string(CODIFF_SOURCE_DIR) + "/scenarios/intersection.yaml";
  std::string weights = std::string(CODIFF_SOURCE_DIR) + "/models/pointpillars_cpu.pt";
  std::string early_weights = std::string(CODIFF_SOURCE_DIR) + "/models/pointpillars_early.pt";
  int frames = 8, threads = 2;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--scenario")) scenario_file = argv[i + 1];
    if (!std::strcmp(argv[i], "--weights")) weights = argv[i + 1];
    if (!std::strcmp(argv[i], "--early-weights")) early_weights = argv[i + 1];
    if (!std::strcmp(argv[i], "--frames")) frames = std::atoi(argv[i + 1]);
    if (!std::strcmp(argv[i], "--threads")) threads = std::atoi(argv[i + 1]);
  }
  codiff::RetainLargeAllocations();
  try {
    cp::SetDetectorThreads(threads);
    const cp::Detector detector = cp::Detector::Load(weights);
    const cp::Detector early = cp::Detector::Load(early_weights);
    // The learnt layers' time does not depend on what they learnt: the detector with them as
    // they start.
    std::map<std::string, std::unique_ptr<cp::Detector>> learnt;
    for (const char* method : {"v2vnet", "v2xvit", "codiff"}) {
      cp::DetectorConfig config = detector.config();
      config.trained_for = method;
      learnt[method] = std::make_unique<cp::Detector>(config, 1);
      learnt[method]->CopyWeightsFrom(detector, weights);
    }
    auto layer_parameters = [&](const char* method) {
      return static_cast<long long>(learnt[method]->parameter_count() - detector.parameter_count());
    };
    std::printf(
        "V2VNet layers: %lld parameters (%d channels at twice the head's stride, %d rounds)\n",
        layer_parameters("v2vnet"), cp::detail::kV2VNetHidden, cp::detail::kV2VNetRounds);
    std::printf(
        "V2X-ViT layers: %lld parameters (width %d at twice the head's stride, %d blocks, %d "
        "heads, windows %d and %d cells)\n",
        layer_parameters("v2xvit"), cp::detail::kV2XViTWidth, cp::detail::kV2XViTLayers,
        cp::detail::kV2XViTHeads, cp::detail::V2XViTWindows()[0], cp::detail::V2XViTWindows()[1]);
    {
      const cp::tcm::TcmLayers tcm = learnt["codiff"]->state().net->tcm();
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
    codiff::sim::Scenario scenario = codiff::sim::LoadScenario(scenario_file);
    scenario.frames = 10 * frames;
    cp::SimulatedFrames source(scenario, -1, 10);
    std::printf("fusion_bench: %s, %d threads, ego + 2 senders, %d frames\n",
                source.Describe().c_str(), threads, frames);
    std::map<std::string, std::vector<double>> ms, bits;
    std::map<std::string, std::vector<double>> stage, sampling;
    while (std::optional<cp::CooperativeFrame> frame = source.Next()) {
      if (frame->agents.size() < 3) continue;
      // Each sender's detector pass, on its own computer: its boxes and its map.
      std::vector<cf::EncodedAgent> sent;
      for (std::size_t a = 1; a < 3; ++a) {
        const cp::AgentFrame& agent = frame->agents[a];
        sent.push_back(cf::EncodeAndDetect(detector,
                                           cp::MakeSample(agent.cloud, cp::SensorHeight(agent)),
                                           /*scales=*/true));
      }
      const cp::AgentFrame& ego = frame->agents[0];
      const double height = cp::SensorHeight(ego);
      const cp::DetectorSample ego_sample = cp::MakeSample(ego.cloud, height);
      std::vector<cp::PlacedDetections> boxes;
      std::vector<cp::PlacedCloud> clouds;
      std::vector<cf::PlacedMap> maps;
      for (std::size_t a = 1; a < 3; ++a) {
        boxes.push_back({frame->agents[a].lidar, &sent[a - 1].boxes});
        clouds.push_back({frame->agents[a].lidar, &frame->agents[a].cloud});
        maps.push_back({&sent[a - 1].map, frame->agents[a].lidar});
      }
      {
        const codiff::Stopwatch w;
        (void)detector.DetectInGroundFrame(ego_sample);
        ms["none"].push_back(w.Milliseconds());
      }
      {
        const codiff::Stopwatch w;
        const std::vector<cp::Detection> own = detector.DetectInGroundFrame(ego_sample);
        (void)cp::LateFusion(ego.lidar, own, boxes, detector.config().postprocess);
        ms["late"].push_back(w.Milliseconds());
        for (const auto& p : boxes) bits["late"].push_back(cp::kBitsPerBox * p.boxes->size());
      }
      {
        const codiff::Stopwatch w;
        (void)early.DetectInGroundFrame(
            cp::EarlyFusionSample(ego.lidar, ego.cloud, height, clouds));
        ms["early"].push_back(w.Milliseconds());
        for (const auto& c : clouds) bits["early"].push_back(cp::kBitsPerPoint * c.cloud->size());
      }
      for (const std::string& method : cf::IntermediateMethods()) {
        const codiff::Stopwatch w;
        const cf::FeatureMap own = cf::EncodeAgent(detector, ego_sample, cf::FusesScales(method));
        // An ablation runs on the weights of its method (codiff-base on codiff's).
        const std::string& weights_of = cp::FindCooperativeMethod(method)->trained_for();
        (void)cf::IntermediateFusion(learnt.count(weights_of) ? *learnt[weights_of] : detector,
                                     method, {&own, ego.lidar}, maps);
        ms[method].push_back(w.Milliseconds());
        for (const auto& m : maps) {
          bits[method].push_back(static_cast<double>(cf::MessageBits(method, *m.map)));
        }
      }
      // The feature path's stages.
      torch::NoGradGuard no_grad;
      const cf::FeatureGrid grid = cf::FeatureGrid::OfDetector(detector.config());
      {
        const codiff::Stopwatch w;
        (void)cf::EncodeAgent(detector, ego_sample);
        stage["encode (ego)"].push_back(w.Milliseconds());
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
        fused[2] = cf::FuseAgents("v2vnet", agents, *learnt["v2vnet"]->state().net);
        stage["fuse: v2vnet"].push_back(w.Milliseconds());
      }
      {
        const codiff::Stopwatch w;
        fused[3] = cf::FuseAgents("v2xvit", agents, *learnt["v2xvit"]->state().net);
        stage["fuse: v2xvit"].push_back(w.Milliseconds());
      }
      {
        const codiff::Stopwatch w;
        (void)cf::FuseAgents("codiff", agents, *learnt["codiff"]->state().net);
        stage["fuse: codiff (TCM, 1 step)"].push_back(w.Milliseconds());
      }
      {
        // The denoiser alone, once, and every sampler and step count of the paper's table.
        cp::tcm::TcmLayers tcm = learnt["codiff"]->state().net->tcm();
        const cf::StackedAgents stacked = cf::Stack(agents);
        const cp::tcm::ConditionSlots condition = tcm->MakeCondition(stacked.maps, stacked.masks);
        const torch::Tensor z = tcm->codec()->Encode(fused[1].unsqueeze(0));
        const codiff::Stopwatch w;
        (void)tcm->denoiser()->forward(z, torch::full({1}, 100, torch::kInt64), condition);
        stage["denoiser call"].push_back(w.Milliseconds());
        const cp::tcm::TcmConfig trained = tcm->config();
        for (const char* sampler : {"ddim", "ddpm"}) {
          for (const int k : {1, 2, 4, 8, 10}) {
            cp::tcm::TcmConfig c = trained;
            c.sampler = sampler, c.sampling_steps = k;
            tcm->SetSampling(c);
            const codiff::Stopwatch ws;
            (void)tcm->Fuse(fused[1], stacked.maps, stacked.masks, 1);
            sampling[std::string(sampler) + " " + std::to_string(k)].push_back(ws.Milliseconds());
          }
        }
        tcm->SetSampling(trained);
      }
      cp::detail::HeadOutput out;
      {
        const codiff::Stopwatch w;
        out = detector.state().net->Heads(fused[1].unsqueeze(0));
        stage["heads"].push_back(w.Milliseconds());
      }
      {
        const codiff::Stopwatch w;
        (void)cp::detail::DecodeDetections(detector.config(), out);
        stage["decode (peaks, NMS)"].push_back(w.Milliseconds());
      }
    }
    const double late = Median(ms["late"]);
    std::printf("%-8s %10s %8s %12s\n", "method", "ms/frame", "vs late", "Mbit/message");
    for (const cp::MethodInfo& m : cp::CooperativeMethods()) {
      if (!ms.count(m.name)) continue;
      std::vector<double> b = bits[m.name];
      double mean = 0;
      for (double x : b) mean += x;
      mean = b.empty() ? 0 : mean / b.size() / 1e6;
      std::printf("%-8s %10.1f %8.2f %12.3f\n", m.name.c_str(), Median(ms[m.name]),
                  Median(ms[m.name]) / late, mean);
    }
    std::printf("feature path stages (median ms):\n");
    for (const auto& [name, v] : stage) std::printf("  %-26s %8.1f\n", name.c_str(), Median(v));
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
        "encoder, warping, fusion, heads and decoding)\n");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fusion_bench: %s\n", e.what());
    return 1;
  }
}
