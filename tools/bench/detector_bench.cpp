// detector_bench [--scenario FILE] [--repeats N] [--threads T] [--weights FILE] [--help]
// CPU sizing of the detector: forward (inference) and forward + backward (one training step)
// ms per frame on real sweeps of a scenario, for the default size and one smaller and one larger
// alternative, with ratios against the default measured in the same run; then the trained
// weights (default: the shipped ones), whose few confident peaks make NMS cheaper than an
// untrained head's thousands of near-threshold ones — the latency a user sees.
#include <CLI/CLI.hpp>
#include <array>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "pipeline/detector/detector.h"
#include "pipeline/detector/pillars.h"
#include "pipeline/detector/trainer.h"
#include "pipeline/frame_source.h"
#include "sim/base/memory.h"
#include "sim/scenario.h"
#include "tools/flags.h"

namespace {

using codiff::pipeline::DetectorConfig;

struct Variant {
  const char* name;
  DetectorConfig config;
};

std::vector<Variant> Variants() {
  Variant small{"small (0.4 m, 16/32/64 ch, up 32)", {}};
  small.config.network.pillar_channels = 16;
  small.config.network.channels = {16, 32, 64};
  small.config.network.upsample_channels = 32;
  Variant standard{"default (0.4 m, 32/64/128 ch, up 64)", {}};
  Variant large{"large (0.4 m, 64/128/256 ch, layers 3/5/5, up 128)", {}};
  large.config.network.pillar_channels = 64;
  large.config.network.channels = {64, 128, 256};
  large.config.network.layers = {3, 5, 5};
  large.config.network.upsample_channels = 128;
  return {small, standard, large};
}

double Ms(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - since)
      .count();
}

struct Flags {
  std::string scenario = std::string(CODIFF_SOURCE_DIR) + "/scenarios/urban_grid.yaml";
  int repeats = 5, threads = 2;
  std::string weights = std::string(CODIFF_SOURCE_DIR) + "/models/pointpillars_cpu.pt";
};

// How full the pillar budget is on real sweeps (pillars beyond the cap are dropped).
void PrintPillarBudget(const codiff::pipeline::CooperativeFrame& frame) {
  const codiff::pipeline::DetectorConfig c;
  codiff::pipeline::Pillarizer pillarizer(c.grid);
  for (const codiff::pipeline::AgentFrame& agent : frame.agents) {
    const codiff::pipeline::DetectorSample s =
        codiff::pipeline::MakeSample(agent.cloud, codiff::pipeline::SensorHeight(agent));
    codiff::pipeline::PillarBatch batch;
    pillarizer.Run(s.x.data(), s.y.data(), s.z.data(), s.intensity.data(), s.x.size(), &batch);
    std::printf("agent %d: %lld points in the grid, %d pillars (cap %d), %lld dropped\n", agent.id,
                static_cast<long long>(batch.points_in_grid), batch.pillars, c.grid.max_pillars,
                static_cast<long long>(batch.points_dropped));
  }
}

// Every agent's sweep of `frame` as a training sample for `config`.
std::vector<codiff::pipeline::DetectorSample> Samples(
    const codiff::pipeline::CooperativeFrame& frame, const DetectorConfig& config) {
  std::vector<codiff::pipeline::DetectorSample> samples;
  for (std::size_t a = 0; a < frame.agents.size(); ++a) {
    samples.push_back(codiff::pipeline::MakeTrainingSample(frame, a, config));
  }
  return samples;
}

// A variant's forward and forward + backward ms per frame, after a warm-up each, and its
// parameter count.
std::array<double, 3> TimeVariant(const Variant& v, const codiff::pipeline::CooperativeFrame& frame,
                                  int repeats) {
  codiff::pipeline::Detector detector(v.config, 1);
  const std::vector<codiff::pipeline::DetectorSample> samples = Samples(frame, v.config);
  detector.DetectInGroundFrame(samples[0]);  // warm-up
  auto start = std::chrono::steady_clock::now();
  for (int r = 0; r < repeats; ++r) detector.DetectInGroundFrame(samples[r % samples.size()]);
  const double forward = Ms(start) / repeats;
  codiff::pipeline::TrainConfig train;
  train.batch_size = 1;
  codiff::pipeline::DetectorTrainer trainer(&detector, train);
  trainer.Step({samples[0]});  // warm-up
  start = std::chrono::steady_clock::now();
  for (int r = 0; r < repeats; ++r) trainer.Step({samples[r % samples.size()]});
  const double step = Ms(start) / repeats;
  return {forward, step, static_cast<double>(detector.parameter_count())};
}

// Times and prints every variant, with ratios against the default; returns the default's
// forward ms.
double PrintVariants(const codiff::pipeline::CooperativeFrame& frame, int repeats) {
  std::printf("%-52s %10s %9s %11s %9s %9s\n", "variant", "params", "fwd ms", "fwd+bwd ms", "fwd x",
              "train x");
  double base_forward = 0, base_train = 0;
  std::vector<std::array<double, 3>> rows;
  for (const Variant& v : Variants()) {
    rows.push_back(TimeVariant(v, frame, repeats));
    if (v.config.network.channels[0] == 32)
      base_forward = rows.back()[0], base_train = rows.back()[1];
  }
  const std::vector<Variant> variants = Variants();
  for (std::size_t i = 0; i < rows.size(); ++i) {
    std::printf("%-52s %10.0f %9.1f %11.1f %9.2f %9.2f\n", variants[i].name, rows[i][2], rows[i][0],
                rows[i][1], rows[i][0] / base_forward, rows[i][1] / base_train);
  }
  return base_forward;
}

// The trained weights' forward ms per frame, against the default variant's `base_forward`.
void PrintTrained(const std::string& weights, const codiff::pipeline::CooperativeFrame& frame,
                  int repeats, double base_forward) {
  const codiff::pipeline::Detector trained = codiff::pipeline::Detector::Load(weights);
  const std::vector<codiff::pipeline::DetectorSample> samples = Samples(frame, trained.config());
  std::size_t boxes = 0;
  trained.DetectInGroundFrame(samples[0]);  // warm-up
  const auto start = std::chrono::steady_clock::now();
  for (int r = 0; r < repeats; ++r)
    boxes += trained.DetectInGroundFrame(samples[r % samples.size()]).size();
  const double forward = Ms(start) / repeats;
  std::printf("%-52s %10lld %9.1f %11s %9.2f %9s  (%.1f boxes per frame; %s)\n", "trained weights",
              static_cast<long long>(trained.parameter_count()), forward, "-",
              forward / base_forward, "-", static_cast<double>(boxes) / repeats, weights.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  Flags flags;
  CLI::App app(
      "CPU sizing of the detector: forward and forward + backward ms per frame on real sweeps of "
      "a scenario, for the default size and a smaller and a larger one, with ratios against the "
      "default; then the trained weights' forward, the latency a user sees.",
      "detector_bench");
  app.add_option("--scenario", flags.scenario, "scenario YAML (default scenarios/urban_grid.yaml)");
  app.add_option("--repeats", flags.repeats, "timed passes per variant (default 5)")
      ->check(codiff::tools::IntAtLeast(1));
  app.add_option("--threads", flags.threads, "libtorch threads (default 2)")
      ->check(codiff::tools::IntAtLeast(1));
  app.add_option("--weights", flags.weights,
                 "trained weights to time (default models/pointpillars_cpu.pt)");
  CLI11_PARSE(app, argc, argv);
  codiff::RetainLargeAllocations();
  try {
    codiff::pipeline::SetDetectorThreads(flags.threads);
    codiff::sim::Scenario scenario = codiff::sim::LoadScenario(flags.scenario);
    scenario.frames = 2;
    codiff::pipeline::SimulatedFrames source(scenario);
    const codiff::pipeline::CooperativeFrame frame = *source.Next();
    std::printf(
        "detector_bench: %s, %zu agents' sweeps (%zu points for agent 0), %d threads, "
        "%d repeats\n",
        source.Describe().c_str(), frame.agents.size(), frame.agents[0].cloud.size(), flags.threads,
        flags.repeats);
    PrintPillarBudget(frame);
    const double base_forward = PrintVariants(frame, flags.repeats);
    PrintTrained(flags.weights, frame, flags.repeats, base_forward);
    std::printf(
        "(fwd: DetectInGroundFrame() incl. pillarisation and NMS; fwd+bwd: one training step of "
        "batch 1 "
        "incl. target assignment and Adam)\n");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "detector_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
