// tcm_bench [--scenario FILE] [--seeds A,B,...] [--frames N] [--scan-every K] [--weights FILE]
//           [--sigma S] [--delay-frames K] [--calibrated-share P] [--ego ID]
//           [--oracle-fraction F] [--json FILE]
// What CoDiff's Time Calibration Module does to the fused map, against the most it could do.
// On held-out episodes, the cooperative samples `codiff train tcm` learns from: every agent in
// turn the ego (or the agent --ego names), its nearest senders (up to 4 within 70 m), each
// sender's believed pose the true one plus Gaussian noise of σ (m in x and y, degrees in
// heading), its sweep of tick t − k with k uniform in 0..K, a share P of the senders placed as a
// calibrating aligner would place them (CooperativeSampling). Each ego-frame goes through the
// codiff weights' heads nine ways:
//   ego-only    the ego's own map;
//   base        the TCM's base fusion of the messages as received (codiff-base of weights that
//               decode residual);
//   D(E(base))  the base through the codec (codiff-base of weights that decode in full);
//   codiff      the TCM's fusion of them as `codiff run` samples it (TcmLayers::Fuse);
//   D(z0)       codiff's sampled latent decoded in full, whatever the weights decode;
//   oracle      the base with its latent replaced by the truth's, decoded residually: base +
//               D(E(truth)) − D(E(base));
//   D(E(truth)) the truth's latent decoded in full. These two are what a denoiser that found the
//               truth's latent exactly gives (not a bound: another latent may decode nearer);
//   oracle×F    the latent moved the fraction F of the way to the truth's everywhere, decoded
//               residually: a denoiser that closes the gap evenly, by 1 − (1 − F)² in squared
//               error (F = 0.2: the 36 % a regressor on the latent level closes);
//   truth       the same agents' sweeps of tick t placed with their true poses and fused alike
//               (the TCM's testbed target): what perfect calibration and time alignment give.
// Per row: AP@0.5 and AP@0.7 with the paired episode-bootstrap difference against base, and the
// map's mean squared distance from truth's per element, with its ratio against base's. And the
// latents' squared distances from E(truth) per element: of E(base), the gap the denoiser is
// asked to close, and of ẑ0, what it left.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/cooperative/fusion.h"
#include "pipeline/detector/detector.h"
#include "pipeline/detector/network.h"
#include "pipeline/evaluator.h"
#include "pipeline/frame_source.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/ground_truth.h"
#include "pipeline/run/run_spec.h"
#include "pipeline/tcm/tcm_layers.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/progress.h"
#include "sim/scenario.h"
#include "tools/flags.h"
#include "tools/shipped.h"

namespace {

namespace cp = codiff::pipeline;
namespace cf = codiff::pipeline::fusion;
namespace tcm = codiff::pipeline::tcm;

// One way of making the map the heads read, and what it gave.
struct Row {
  explicit Row(std::string n) : name(std::move(n)) {}
  std::string name;
  std::vector<cp::EvalFrame> frames;
  double squared_distance = 0;  ///< Σ over samples of the map's mean squared distance from truth
};

struct Flags {
  std::string scenario = codiff::tools::ShippedScenario("intersection.yaml");
  std::vector<std::int64_t> seeds{21, 22, 23};
  int frames = 100, scan_every = 5;
  std::string weights = codiff::tools::FindShippedWeights("fusion_codiff.pt");
  cp::CooperativeSampling sampling;
  std::optional<int> ego;  ///< the ego's agent id; none: every agent in turn
  double oracle_fraction = 0.2;
  std::string json;
};

// The ego's boxes from a map in its G, in its L, less its own vehicle.
std::vector<cp::ScoredBox> Detect(const cp::Detector& detector, const torch::Tensor& map,
                                  double sensor_height, const std::optional<cp::Box3d>& own) {
  std::vector<cp::Detection> boxes =
      cp::net::DecodeDetections(detector.config(), cp::net::Heads(detector, map.unsqueeze(0)));
  cp::GroundToLidar(sensor_height, &boxes);
  if (own) boxes = cp::DropOwnVehicle(boxes, *own);
  std::vector<cp::ScoredBox> scored;
  for (const cp::Detection& d : boxes) scored.push_back({d.box, d.score});
  return scored;
}

double MeanSquaredDistance(const torch::Tensor& a, const torch::Tensor& b) {
  return (a - b).pow(2).mean().item<double>();
}

void AddFlags(CLI::App* app, Flags* flags) {
  using codiff::tools::IntAtLeast;
  app->add_option("--scenario", flags->scenario, "scenario YAML")->check(CLI::ExistingFile);
  app->add_option("--seeds", flags->seeds, "episodes (comma-separated)")
      ->delimiter(',')
      ->check(codiff::tools::Seed());
  app->add_option("--frames", flags->frames, "ticks per episode")->check(IntAtLeast(1));
  app->add_option("--scan-every", flags->scan_every, "evaluate every N-th tick")
      ->check(IntAtLeast(1));
  app->add_option("--weights", flags->weights, "codiff weights (default models/fusion_codiff.pt)");
  app->add_option("--sigma", flags->sampling.sigma_max,
                  "pose noise of every sender (m in x and y, degrees in heading)")
      ->check(codiff::tools::NonNegativeReal());
  app->add_option("--delay-frames", flags->sampling.max_delay_frames,
                  "each sender's sweep is of tick t - k, k uniform in 0..K (100 ms ticks)")
      ->check(codiff::tools::IntInRange(0, 10));
  app->add_option("--calibrated-share", flags->sampling.calibrated_share,
                  "share of senders placed as a calibrating aligner would (residual 0.15 m = deg)")
      ->check(CLI::Range(0.0, 1.0));
  app->add_option("--ego", flags->ego,
                  "agent id of the ego (as codiff run's; default: every agent in turn, as "
                  "codiff train tcm draws them)");
  app->add_option("--oracle-fraction", flags->oracle_fraction,
                  "F of the row oracle×F: the latent moved this share of the way to the truth's "
                  "(default 0.2)")
      ->check(CLI::Range(0.0, 1.0));
  app->add_option("--json", flags->json, "also write the results to this JSON file");
}

// What the bench runs on: the codiff weights and their TCM, the scenario, and how it evaluates.
struct Setup {
  cp::Detector detector;
  tcm::TcmLayers layers;
  codiff::sim::Scenario scenario;
  codiff::sim::EvaluationConfig eval;  ///< the ground truth's settings, over the grid's range
  cp::EvalOptions options;             ///< AP at IoU 0.5 and 0.7 over the grid's range
};

Setup Load(const Flags& flags) {
  cp::Detector detector = cf::LoadMethodWeights(flags.weights);
  tcm::TcmLayers layers = cf::LayersOf(detector).tcm;
  if (!layers) {
    throw codiff::MakeError("--weights: ", flags.weights,
                            " has no TCM layers (expected weights trained for codiff)");
  }
  codiff::sim::Scenario scenario = codiff::sim::LoadScenario(flags.scenario);
  scenario.frames = flags.frames;
  codiff::sim::EvaluationConfig eval = scenario.evaluation;
  eval.range = cp::GridTruthRange(detector.config().grid);
  cp::EvalOptions options;
  options.range = cp::GridEvalRange(detector.config().grid);
  options.iou_thresholds = {0.5, 0.7};
  return {std::move(detector), layers, std::move(scenario), eval, options};
}

// What the rows and the latents gave over every ego-frame.
struct Totals {
  std::vector<Row> rows;
  double base_latent_distance = 0, sample_latent_distance = 0;
  std::int64_t samples = 0, fallbacks = 0, evaluated_ticks = 0;
};

Totals NewTotals() {
  Totals t;
  for (const char* name : {"ego-only", "base", "D(E(base))", "codiff", "D(z0)", "oracle",
                           "D(E(truth))", "oracle×F", "truth"})
    t.rows.emplace_back(name);
  return t;
}

// The nine maps of one cooperative sample, in the rows' order; adds the latents' distances
// from E(truth) and a non-finite sample's fallback to `totals`.
std::vector<torch::Tensor> RowMaps(const cp::Detector& detector, tcm::TcmLayers& layers,
                                   const torch::Tensor& own_map, const cp::DetectorSample& sample,
                                   double fraction, Totals* totals) {
  const cf::LevelAgents received = cf::SampleAgents(detector, {own_map}, sample, /*scales=*/false);
  const cf::LevelAgents placed_truly =
      cf::SampleAgents(detector, {own_map}, sample, /*scales=*/false, /*truth=*/true);
  const std::vector<cf::AgentMap>& agents = received.levels()[0];
  std::vector<torch::Tensor> maps, masks;
  for (const cf::AgentMap& a : agents) maps.push_back(a.features), masks.push_back(a.mask);
  // As codiff-base, then codiff, run (feature_fusion.cpp's FuseAgents).
  const torch::Tensor weights = cf::TcmBaseWeights(agents, layers->config());
  const torch::Tensor base = cf::WeightedSum(agents, weights);
  const torch::Tensor truth = cf::TcmBase(placed_truly.levels()[0], layers->config());
  const tcm::AgentMeta meta = cf::MetaOf(agents);
  const tcm::TcmLayersImpl::Sampled sampled =
      layers->SampleLatent(base, maps, masks, tcm::kRunTimeSeed, {}, weights, &meta);
  const torch::Tensor& z_base = sampled.z_base;
  // Fuse's map of this very sample (test TcmLayers.SampleLatentIsWhatFuseDecodes): a
  // non-finite one falls back to the base, and its latent rows take E(base).
  const bool finite = torch::isfinite(sampled.z0).all().item<bool>();
  if (!finite) ++totals->fallbacks;
  const torch::Tensor z0 = finite ? sampled.z0 : z_base;
  const torch::Tensor codiff = finite ? layers->Decode(z0, base.unsqueeze(0), z_base)[0] : base;
  const torch::Tensor z_truth = layers->codec()->Encode(truth.unsqueeze(0));
  const torch::Tensor decoded_base = layers->codec()->Decode(z_base)[0];
  const torch::Tensor decoded_sample = layers->codec()->Decode(z0)[0];
  const torch::Tensor decoded_truth = layers->codec()->Decode(z_truth)[0];
  const torch::Tensor oracle = (base + decoded_truth - decoded_base);
  const torch::Tensor part = z_base + fraction * (z_truth - z_base);
  const torch::Tensor partial = base + layers->codec()->Decode(part)[0] - decoded_base;
  totals->base_latent_distance += MeanSquaredDistance(z_base, z_truth);
  totals->sample_latent_distance += MeanSquaredDistance(z0, z_truth);
  return {own_map, base,          decoded_base, codiff, decoded_sample,
          oracle,  decoded_truth, partial,      truth};
}

// The ego's ground truth: visible when seen by the ego or by a sender of the sample
// (GroundTruth's rule, over those agents only).
std::vector<cp::GtBox> SampleTruth(const cp::CooperativeFrame& frame, std::size_t ego,
                                   const Flags& flags, const codiff::sim::EvaluationConfig& eval) {
  std::vector<std::size_t> fused = cp::SampledSenders(frame, ego, flags.sampling);
  fused.push_back(ego);
  std::vector<cp::GtBox> ground_truth;
  for (const cp::GroundTruthBox& b : cp::GroundTruth(frame, ego, eval)) {
    bool visible = false;
    for (const std::size_t a : fused) visible |= b.points_per_agent.at(a) >= eval.min_points;
    ground_truth.push_back({{b.center, b.size, b.yaw},
                            visible,
                            codiff::sim::ActorClassName(b.cls),
                            b.points_per_agent.at(ego)});
  }
  return ground_truth;
}

// One ego-frame: its cooperative sample (of `sample_seed`) through the nine maps, each map's
// boxes scored against the ego's truth; nothing when the ego's sweeps filled no pillar.
void EvaluateEgo(const Flags& flags, Setup& setup, std::int64_t seed,
                 const cp::CooperativeFrame& frame, std::size_t ego, std::uint64_t sample_seed,
                 const std::vector<const cp::CooperativeFrame*>& past, Totals* totals) {
  const cp::Detector& detector = setup.detector;
  const cp::DetectorSample sample = cp::CooperativeTrainingSample(
      frame, ego, detector.config(), flags.sampling, sample_seed, past);
  torch::NoGradGuard no_grad;
  const std::optional<cp::net::HeadOutput> own = cp::net::Forward(detector, sample);
  if (!own) return;  // no pillar: no map
  const std::vector<torch::Tensor> row_maps =
      RowMaps(detector, setup.layers, own->features[0], sample, flags.oracle_fraction, totals);
  const cp::AgentFrame& e = frame.agents[ego];
  const double h = cp::SensorHeight(e);
  const std::optional<cp::Box3d> own_vehicle = cp::OwnVehicle(frame, e);
  const std::vector<cp::GtBox> ground_truth = SampleTruth(frame, ego, flags, setup.eval);
  // "seed:tick.ego": the episode (EpisodeOf) is the seed, whose egos share one scene.
  const std::string id =
      std::to_string(seed) + ":" + std::to_string(frame.tick) + "." + std::to_string(ego);
  const torch::Tensor& truth = row_maps.back();
  for (std::size_t r = 0; r < totals->rows.size(); ++r) {
    totals->rows[r].frames.push_back(
        {id, Detect(detector, row_maps[r], h, own_vehicle), ground_truth});
    totals->rows[r].squared_distance += MeanSquaredDistance(row_maps[r], truth);
  }
  ++totals->samples;
}

// Every evaluated tick of every seed's episode, each agent (or --ego's) in turn the ego.
Totals Evaluate(const Flags& flags, Setup& setup) {
  Totals totals = NewTotals();
  const int delays = flags.sampling.max_delay_frames;
  std::unique_ptr<codiff::ProgressBar> progress;  // of evaluated ticks, once the first source says
  std::int64_t frames_done = 0;
  for (const std::int64_t seed : flags.seeds) {
    cp::SimulatedFrames source(setup.scenario, seed, flags.scan_every, delays);
    if (!progress) {
      progress = std::make_unique<codiff::ProgressBar>(
          "tcm_bench", source.size() * static_cast<std::int64_t>(flags.seeds.size()));
    }
    cp::FrameHistory recent(static_cast<std::size_t>(delays));  // for delayed senders
    std::uint64_t made = 0;  // samples of this seed: each its own noise
    while (std::optional<cp::CooperativeFrame> frame = source.Next()) {
      const std::vector<const cp::CooperativeFrame*> past =
          cp::PastFrames(recent, frame->tick, delays);
      if (!frame->history_only) {
        ++totals.evaluated_ticks;
        for (std::size_t ego = 0; ego < frame->agents.size(); ++ego) {
          if (flags.ego && frame->agents[ego].id != *flags.ego) continue;
          EvaluateEgo(flags, setup, seed, *frame, ego,
                      static_cast<std::uint64_t>(seed) * 0x9E3779B97F4A7C15ULL + made++, past,
                      &totals);
        }
        progress->Update(++frames_done, std::to_string(totals.samples) + " ego-frames");
      }
      if (delays > 0) recent.Push(std::move(*frame));
    }
  }
  if (progress) progress->Finish();
  return totals;
}

// @throws codiff::Error when no tick was evaluated or no ego-frame had a map.
void RequireSamples(const Flags& flags, const Totals& totals) {
  if (totals.evaluated_ticks == 0) {
    throw codiff::MakeError("--scan-every ", flags.scan_every, ": no tick of ", flags.frames,
                            " evaluated (expected at most --frames)");
  }
  if (totals.samples == 0) {
    throw codiff::MakeError(flags.ego
                                ? "--ego " + std::to_string(*flags.ego) +
                                      ": no such agent, or its sweeps filled no pillar"
                                : std::string("no ego-frame had a map (no pillar in any sweep)"));
  }
}

// The run's settings, the TCM's sampling and the latents' distances.
void PrintHeader(const Flags& flags, const cp::Detector& detector, const Totals& totals) {
  std::string seeds_text;
  for (const std::int64_t s : flags.seeds)
    seeds_text += (seeds_text.empty() ? "" : ",") + std::to_string(s);
  std::printf(
      "tcm_bench: %s, seeds %s, %d ticks every %d, %s the ego (%lld ego-frames); sigma "
      "%g m = deg, sweeps of t - k with k in 0..%d, %g of the senders placed as an aligner would\n",
      flags.scenario.c_str(), seeds_text.c_str(), flags.frames, flags.scan_every,
      flags.ego ? ("agent " + std::to_string(*flags.ego)).c_str() : "every agent",
      static_cast<long long>(totals.samples), flags.sampling.sigma_max,
      flags.sampling.max_delay_frames, flags.sampling.calibrated_share);
  std::printf("weights %s: TCM %s; %lld non-finite samples fell back to the base\n",
              flags.weights.c_str(), cf::DescribeTcmSampling(detector).c_str(),
              static_cast<long long>(totals.fallbacks));
  const double n = static_cast<double>(totals.samples);
  std::printf(
      "latents, squared distance from E(truth) per element: E(base) %.4f, codiff's z0 %.4f "
      "(%.2fx)\n",
      totals.base_latent_distance / n, totals.sample_latent_distance / n,
      totals.base_latent_distance > 0 ? totals.sample_latent_distance / totals.base_latent_distance
                                      : 0.0);
}

nlohmann::json IntervalJson(const cp::ApInterval& d) {
  return nlohmann::json{{"value", cp::ApJson(d.value)}, {"low", d.low}, {"high", d.high}};
}

// The rows' table (AP, its paired difference against base's, the distance from truth's map and
// its ratio against base's); returns the rows for the JSON file.
nlohmann::json PrintRows(const Totals& totals, const cp::EvalOptions& options) {
  std::printf("%-11s %7s %7s %28s %28s %13s %8s\n", "map", "AP@0.5", "AP@0.7", "AP@0.5 - base",
              "AP@0.7 - base", "|map-truth|^2", "vs base");
  const Row& base_row = totals.rows[1];
  const double samples = static_cast<double>(totals.samples);
  nlohmann::json out_rows = nlohmann::json::array();
  for (const Row& r : totals.rows) {
    const std::vector<cp::ApInterval> aps = cp::BootstrapAps(r.frames, options);
    const std::vector<cp::ApInterval> gains = cp::BootstrapAps(r.frames, options, &base_row.frames);
    const double distance = r.squared_distance / samples;
    const double base_distance = base_row.squared_distance / samples;
    const double ratio = base_distance > 0 ? distance / base_distance : 0.0;
    std::printf("%-11s %7s %7s %28s %28s %13.5f %7.2fx\n", r.name.c_str(),
                cp::FormatAp(aps[0].value).c_str(), cp::FormatAp(aps[1].value).c_str(),
                cp::FormatDifference(gains[0]).c_str(), cp::FormatDifference(gains[1]).c_str(),
                distance, ratio);
    out_rows.push_back({{"map", r.name},
                        {"ap50", cp::ApJson(aps[0].value)},
                        {"ap70", cp::ApJson(aps[1].value)},
                        {"ap50_minus_base", IntervalJson(gains[0])},
                        {"ap70_minus_base", IntervalJson(gains[1])},
                        {"squared_distance_from_truth", distance},
                        {"squared_distance_vs_base", ratio}});
  }
  std::printf(
      "(codiff closer to truth than base, ratio < 1, is the diffusion moving the map towards the "
      "truth; oracle and D(E(truth)) are where a denoiser that found the truth's latent would take "
      "it; truth - base is what "
      "calibration and time alignment leave to gain)\n");
  return out_rows;
}

// The settings and results as --json's file.
void WriteJson(const Flags& flags, const cp::Detector& detector, const Totals& totals,
               const nlohmann::json& rows) {
  const double n = static_cast<double>(totals.samples);
  const nlohmann::json doc{
      {"scenario", flags.scenario},
      {"seeds", flags.seeds},
      {"frames", flags.frames},
      {"scan_every", flags.scan_every},
      {"sigma", flags.sampling.sigma_max},
      {"delay_frames", flags.sampling.max_delay_frames},
      {"calibrated_share", flags.sampling.calibrated_share},
      {"ego", flags.ego ? nlohmann::json(*flags.ego) : nlohmann::json("every agent")},
      {"weights", flags.weights},
      {"sampling", cf::DescribeTcmSampling(detector)},
      {"ego_frames", totals.samples},
      {"fallbacks", totals.fallbacks},
      {"latent_squared_distance_from_truth",
       {{"base", totals.base_latent_distance / n},
        {"codiff_sample", totals.sample_latent_distance / n}}},
      {"rows", rows}};
  codiff::WriteFileAtomically(flags.json, doc.dump(2) + "\n");
}

}  // namespace

int main(int argc, char** argv) {
  Flags flags;
  flags.sampling.sigma_min = flags.sampling.sigma_max = 0.4;
  flags.sampling.max_delay_frames = 1;
  flags.sampling.truth = true;
  CLI::App app(
      "What CoDiff's TCM does to the fused map against the most it could do, on held-out "
      "cooperative samples of codiff train tcm's kind: the heads over ego-only, the base, "
      "D(E(base)), codiff, D(z0), the oracle (base + D(E(truth)) - D(E(base))), D(E(truth)), the "
      "latent moved a fraction of the way to the truth's (oracle×F) and "
      "the truth (true poses, no delay); AP and distance from the truth's map.",
      "tcm_bench");
  AddFlags(&app, &flags);
  return codiff::tools::RunBench(app, argc, argv, [&] {
    flags.sampling.sigma_min = flags.sampling.sigma_max;
    codiff::pipeline::CheckSeeds(flags.seeds, "--seeds");
    if (flags.weights.empty()) throw codiff::MakeError("--weights: no shipped fusion_codiff.pt");
    Setup setup = Load(flags);
    const Totals totals = Evaluate(flags, setup);
    RequireSamples(flags, totals);
    PrintHeader(flags, setup.detector, totals);
    const nlohmann::json rows = PrintRows(totals, setup.options);
    if (!flags.json.empty()) WriteJson(flags, setup.detector, totals, rows);
  });
}
