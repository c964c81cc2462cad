// codiff run <scenario.yaml> [--weights FILE] [--frames N] [--seed S | --seeds S1,S2,...]
//            [--noise 0,0.2,0.4] [--delay MS] [--link MBIT_PER_S]
//            [--methods none,late,late-mc,early,fcooper,fcooper-mc,attfuse,coalign,v2vnet,
//                       v2xvit,codiff,codiff-latent,codiff-base]
//            [--aligners none,pcm,coalign,roco] [--tcm-sampler ddim|ddpm] [--tcm-steps K]
//            [--tcm-start T] [--tcm-base all|observed]
//            [--attack '{agents: [1], kind: ghost}'] [--defence off|reject|drop|both]
//            [--defence-config YAML] [--calibrate-at capture|arrival]
//            [--out PREFIX]
// The online cooperative pipeline: SUMO -> LiDAR -> detector per agent -> channel -> aligner ->
// fusion -> evaluator each tick, with no disk. Prints AP per method x aligner x noise level and
// the pose errors before and after calibration; writes PREFIX.json. With --seeds, one episode
// per seed, pooled, with episode-bootstrap intervals of every AP and of the differences that
// matter (fusion vs ego-only, early vs late, noisy vs noise-free).
#include <algorithm>
#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/cooperative/methods.h"
#include "pipeline/cooperative/runner.h"
#include "pipeline/frame_source.h"
#include "sim/config_io.h"
#include "sim/error.h"
#include "sim/files.h"
#include "sim/progress.h"
#include "tools/commands.h"
#include "tools/flags.h"
#include "tools/run_job.h"

namespace codiff::tools {

namespace {

// Appends every --attack entry to the scenario's channel (strict YAML, sim/attacker.h).
void AddAttacks(const std::vector<std::string>& attacks, sim::ChannelConfig* channel) {
  for (const std::string& attack : attacks) {
    channel->attackers.push_back(
        config::ReadConfigText<sim::AttackerConfig>(attack, "--attack '" + attack + "'"));
  }
}

}  // namespace

RunOutcome ExecuteRun(const RunFlags& flags, bool progress_bars) {
  pipeline::SetDetectorThreads(flags.threads);
  const std::string weights = WeightsOrShipped(flags.weights);
  const pipeline::Detector detector = pipeline::Detector::Load(weights);
  sim::Scenario scenario = sim::LoadScenario(flags.scenario);
  pipeline::RequireKnownClasses(detector.config(), scenario, weights);
  if (flags.frames >= 0) scenario.frames = flags.frames;
  if (flags.delay_ms >= 0) {
    // A delay as long as the run would leave every sender silent: every method = ego-only.
    const double run_ms = 100.0 * scenario.frames;
    if (!(flags.delay_ms < run_ms)) {
      throw MakeError("--delay: expected less than the run's ", scenario.frames,
                      " frames x 100 ms = ", run_ms, " ms, got ", flags.delay_ms, " ms");
    }
    scenario.channel.delay = flags.delay_ms > 0 ? "fixed" : "none";
    scenario.channel.delay_ms = flags.delay_ms;
  }
  if (flags.link_mbps >= 0) scenario.channel.link_mbps = flags.link_mbps;
  AddAttacks(flags.attacks, &scenario.channel);
  for (const sim::AttackerConfig& a : flags.attackers) scenario.channel.attackers.push_back(a);
  sim::Validate(scenario);
  pipeline::CheckDelayFits(sim::Channel(scenario.channel), scenario.frames, flags.scenario);
  pipeline::CooperativeConfig config;
  config.methods = flags.methods;
  config.aligners = flags.aligners;
  config.noise_levels = flags.noise;
  config.ego = flags.ego;
  if (!flags.defence_config.empty()) {
    config.defence =
        config::ReadConfigText<pipeline::DefenceConfig>(flags.defence_config, "--defence-config");
  }
  if (!flags.defence.empty()) config.defence.policy = flags.defence;
  config.calibrate_at = flags.calibrate_at;
  config.feature_frame = flags.feature_frame;
  if (flags.tau2 > 0) config.calibration.tau2 = flags.tau2;
  if (flags.tau1 >= 0) config.calibration.tau1 = flags.tau1;
  if (flags.min_matches > 0) config.calibration.min_matches = flags.min_matches;
  if (!flags.edge_similarity.empty()) config.calibration.edge_similarity = flags.edge_similarity;
  if (!flags.similarity.empty()) config.calibration.similarity = flags.similarity;
  config.Validate("codiff run flags");

  if (!flags.seeds.empty() && flags.seed >= 0) throw MakeError("--seeds: not with --seed");
  RequireDistinctSeeds(flags.seeds);
  // Early fusion's own weights (trained on fused sweeps), when shipped or given and asked for.
  std::unique_ptr<pipeline::Detector> early;
  const std::string early_weights = flags.early_weights.empty()
                                        ? FindShippedWeights("pointpillars_early.pt")
                                        : flags.early_weights;
  const bool wants_early =
      std::find(flags.methods.begin(), flags.methods.end(), "early") != flags.methods.end();
  if (wants_early && !early_weights.empty()) {
    early = std::make_unique<pipeline::Detector>(pipeline::Detector::Load(early_weights));
    pipeline::RequireKnownClasses(early->config(), scenario, early_weights);
  }
  // Each feature method's fine-tuned weights: given, shipped, or none (the detector's, zero-shot).
  std::map<std::string, std::string> fusion_files;
  for (const std::string& entry : flags.fusion_weights) {
    const std::size_t eq = entry.find('=');
    const std::string method = entry.substr(0, eq);
    const pipeline::MethodInfo* info = pipeline::FindCooperativeMethod(method);
    if (eq == std::string::npos || info == nullptr ||
        info->message != pipeline::MessageKind::kFeatures) {
      std::string names;
      for (const pipeline::MethodInfo& m : pipeline::CooperativeMethods()) {
        if (m.message == pipeline::MessageKind::kFeatures) {
          names += (names.empty() ? "" : ", ") + m.name;
        }
      }
      throw MakeError("--fusion-weights: expected METHOD=FILE with a feature method (", names,
                      "), got '", entry, "'");
    }
    fusion_files[method] = entry.substr(eq + 1);
  }
  std::vector<std::unique_ptr<pipeline::Detector>> fusion_detectors;
  std::map<std::string, const pipeline::Detector*> feature;
  std::map<std::string, std::string> fusion_used;  // method -> the weights it runs
  const pipeline::Detector* sampling = nullptr;    // the weights whose TCM samples, as set
  bool based = false;                              // a TCM method ran, whose base --tcm-base sets
  std::string fusion_description;
  for (const std::string& method : flags.methods) {
    const pipeline::MethodInfo* info = pipeline::FindCooperativeMethod(method);
    if (info == nullptr || info->message != pipeline::MessageKind::kFeatures) continue;
    // An ablation runs on the weights of the method it ablates (codiff-base on codiff's).
    const std::string& trained = info->trained_for();
    std::string file = fusion_files.count(method) ? fusion_files[method]
                       : fusion_files.count(trained)
                           ? fusion_files[trained]
                           : FindShippedWeights("fusion_" + trained + ".pt");
    if (file.empty() && info->learnt) {
      throw MakeError(
          "--methods: ", method, " has learnt fusion layers and no weights: give --fusion-weights ",
          trained, "=FILE (",
          trained == "codiff" ? "codiff train tcm" : "codiff train fusion --method " + trained,
          ")");
    }
    if (file.empty()) {
      fusion_description += "; " + method + " zero-shot on the detector's weights";
      fusion_used[method] = "none (zero-shot: " + weights + ")";
      continue;
    }
    // One detector per file: methods on the same weights share its encoder pass.
    const pipeline::Detector* loaded = nullptr;
    for (const auto& [m, f] : fusion_used) {
      if (f == file && feature.count(m)) loaded = feature[m];
    }
    if (loaded == nullptr) {
      fusion_detectors.push_back(
          std::make_unique<pipeline::Detector>(pipeline::Detector::Load(file)));
      loaded = fusion_detectors.back().get();
    }
    const std::string& trained_for = loaded->config().trained_for;
    if (trained_for != trained) {
      throw MakeError(file, ": weights trained for '", trained_for, "', given for '", method, "'",
                      trained != method ? " (which runs on " + trained + "'s weights)" : "");
    }
    feature[method] = loaded;
    fusion_used[method] = file;
    fusion_description += "; " + method + " weights " + file;
    if (pipeline::fusion::UsesTcm(method)) {
      pipeline::fusion::SetTcmBase(*loaded, flags.tcm_base);
      based = true;
      if (!pipeline::fusion::SamplesTcm(method)) {
        fusion_description +=
            " (TCM base: " + (flags.tcm_base.empty() ? loaded->config().tcm.base : flags.tcm_base) +
            ")";
      }
    }
    if (pipeline::fusion::SamplesTcm(method)) {
      sampling = loaded;
      pipeline::fusion::SetTcmSampling(*loaded, flags.tcm_sampler, flags.tcm_steps,
                                       flags.tcm_start);
      fusion_description += " (TCM: " + pipeline::fusion::DescribeTcmSampling(*loaded) + ")";
    }
  }
  if (!based && !flags.tcm_base.empty()) {
    throw MakeError("--tcm-base: only with --methods codiff, codiff-latent or codiff-base");
  }
  if (sampling == nullptr &&
      (!flags.tcm_sampler.empty() || flags.tcm_steps >= 0 || flags.tcm_start >= 0)) {
    throw MakeError(
        "--tcm-sampler, --tcm-steps, --tcm-start: only with --methods codiff or codiff-latent");
  }
  pipeline::CooperativeRunner runner(detector, scenario, config, early.get(), feature);
  // A link too slow for the run would leave its senders silent, as a delay as long as the run.
  if (scenario.channel.link_mbps > 0 && runner.HistoryTicks() >= scenario.frames) {
    throw MakeError(
        flags.link_mbps >= 0 ? std::string("--link") : flags.scenario + ": 'channel.link_mbps'",
        ": at ", scenario.channel.link_mbps, " Mbit/s a message can be ", runner.HistoryTicks(),
        " frames old when it arrives, which does not fit in the run's ", scenario.frames,
        " frames (a faster link, or more --frames)");
  }
  std::vector<std::int64_t> seeds = flags.seeds;
  if (seeds.empty()) seeds.push_back(flags.seed);  // -1: the scenario's own
  std::string sources;
  for (const std::int64_t seed : seeds) {
    // One libsumo simulation at a time: each episode's ends before the next one starts.
    // With --scan-every N the ticks a delayed message comes from are scanned too (as history).
    pipeline::SimulatedFrames source(scenario, seed, flags.scan_every, runner.HistoryTicks());
    if (!flags.seeds.empty()) runner.BeginEpisode(std::to_string(seed));
    sources += (sources.empty() ? "" : " + ") + source.Describe();
    std::optional<ProgressBar> progress;
    if (progress_bars) {
      progress.emplace(seeds.size() > 1 ? "run seed " + std::to_string(seed) : "run",
                       source.size());
    }
    std::int64_t done = 0;
    while (std::optional<pipeline::CooperativeFrame> frame = source.Next()) {
      const bool evaluated = !frame->history_only;
      runner.Process(std::move(*frame));
      if (evaluated && progress) progress->Update(++done);
    }
    if (progress) progress->Finish();
  }
  char channel[200];
  std::snprintf(
      channel, sizeof(channel), "; channel %s %s noise, delay %s %g ms, loss %g%s",
      scenario.channel.mode.c_str(), scenario.channel.noise.c_str(), scenario.channel.delay.c_str(),
      scenario.channel.delay_ms, scenario.channel.loss,
      scenario.channel.link_mbps > 0
          ? (", link " + config::FormatDouble(scenario.channel.link_mbps) + " Mbit/s").c_str()
          : "");
  std::string attackers;
  for (const sim::AttackerConfig& a : scenario.channel.attackers) {
    attackers += "; attacker " + a.kind;
    for (const int id : a.agents) attackers += " " + std::to_string(id);
  }
  const std::string description =
      sources + channel + attackers + "; defence " + config.defence.policy + "; weights " +
      weights + (early ? "; early-fusion weights " + early_weights : "") + fusion_description;
  RunOutcome outcome;
  outcome.tally = runner.tally();
  outcome.options = runner.ReportOptions();
  outcome.description = description;
  outcome.settings = runner.Settings();
  std::string seed_list;
  for (const std::int64_t seed : seeds) {
    seed_list +=
        (seed_list.empty() ? "" : ",") + std::to_string(seed < 0 ? scenario.random_seed : seed);
  }
  outcome.settings.insert(outcome.settings.end(),
                          {{"scenario", flags.scenario},
                           {"seeds", seed_list},
                           {"frames", std::to_string(scenario.frames)},
                           {"scan_every", std::to_string(flags.scan_every)},
                           {"threads", std::to_string(flags.threads)},
                           {"weights", weights},
                           {"early_weights", early ? early_weights : "none"}});
  for (const auto& [method, file] : fusion_used) {
    outcome.settings.emplace_back("fusion_weights." + method, file);
  }
  if (sampling != nullptr) {
    outcome.settings.emplace_back("tcm_sampling", pipeline::fusion::DescribeTcmSampling(*sampling));
    outcome.tcm_fallbacks = pipeline::fusion::TcmFallbacks(*sampling);
    outcome.settings.emplace_back("tcm_fallbacks", std::to_string(outcome.tcm_fallbacks));
  }
  return outcome;
}

namespace {

void RunRun(const RunFlags& flags) {
  const RunOutcome outcome = ExecuteRun(flags, /*progress_bars=*/true);
  if (outcome.tcm_fallbacks > 0) {
    std::fprintf(stderr,
                 "codiff: %lld frames of codiff fell back to the base fusion (non-finite TCM "
                 "sample)\n",
                 static_cast<long long>(outcome.tcm_fallbacks));
  }
  const pipeline::CooperativeReport report = pipeline::MakeCooperativeReport(
      outcome.tally, outcome.options, outcome.description, outcome.settings);
  std::printf("%s", report.Table().c_str());
  if (!flags.out.empty()) {
    sim::WriteFileAtomically(flags.out + ".json", report.Json());
    std::printf("wrote %s.json\n", flags.out.c_str());
  }
}

}  // namespace

void AddRunCommand(CLI::App* app) {
  auto flags = std::make_shared<RunFlags>();
  CLI::App* cmd =
      app->add_subcommand("run", "Online cooperative detection: methods x aligners x noise");
  cmd->add_option("scenario", flags->scenario, "scenario YAML")->required();
  cmd->add_option("--weights", flags->weights, "detector weights (default: the shipped ones)");
  cmd->add_option("--early-weights", flags->early_weights,
                  "early fusion's weights, trained on fused sweeps (default: the shipped "
                  "models/pointpillars_early.pt if present, else --weights on the merged sweeps)");
  cmd->add_option("--fusion-weights", flags->fusion_weights,
                  "METHOD=FILE: a feature method's weights from `codiff train fusion` (default: "
                  "the shipped models/fusion_METHOD.pt if present, else the detector's, "
                  "zero-shot; repeatable)");
  cmd->add_option("--frames", flags->frames, "ticks to run")->check(IntAtLeast(1));
  cmd->add_option("--seed", flags->seed, "random seed (default: the scenario's)")->check(Seed());
  cmd->add_option("--seeds", flags->seeds,
                  "one episode per seed, pooled, with episode-bootstrap intervals")
      ->delimiter(',')
      ->check(Seed());
  cmd->add_option("--noise", flags->noise, "pose-noise levels sigma_t m = sigma_r deg")
      ->delimiter(',');
  cmd->add_option("--delay", flags->delay_ms, "fixed delay in ms (default: the scenario's channel)")
      ->check(NonNegativeReal());
  cmd->add_option("--link", flags->link_mbps,
                  "Mbit/s of each link: a message's age adds its size / bandwidth, and a sender "
                  "sends one at a time (0: no link model; default: the scenario's channel)")
      ->check(NonNegativeReal());
  cmd->add_option("--methods", flags->methods,
                  "comma-separated, of " + pipeline::CooperativeMethodNames() +
                      " (pipeline/cooperative/methods.h)")
      ->delimiter(',');
  cmd->add_option("--aligners", flags->aligners, "none, pcm, coalign, roco")->delimiter(',');
  cmd->add_option("--ego", flags->ego, "agent id of the ego (default 0)");
  cmd->add_option("--scan-every", flags->scan_every, "evaluate every N-th tick")
      ->check(IntAtLeast(1));
  cmd->add_option("--tau2", flags->tau2, "PCM candidate distance (m)")->check(PositiveReal());
  cmd->add_option("--min-matches", flags->min_matches,
                  "PCM's and RoCo's fewest matched objects to calibrate a sender (default 3)")
      ->check(IntAtLeast(1));
  cmd->add_option("--tau1", flags->tau1, "PCM minimum similarity of a kept match")
      ->check(NonNegativeReal());
  cmd->add_option("--edge-similarity", flags->edge_similarity,
                  "PCM edge term: vector (heading-robust, default) | pose (the paper's Eq. 4)")
      ->check(OneOf({"vector", "pose"}));
  cmd->add_option("--similarity", flags->similarity,
                  "PCM similarity terms: both (default, Eq. 7) | edge | distance | nearest "
                  "(Eq. 3's nearest box, no similarity)")
      ->check(OneOf({"both", "edge", "distance", "nearest"}));
  cmd->add_option("--threads", flags->threads, "libtorch threads")->check(IntAtLeast(1));
  cmd->add_option("--attack", flags->attacks,
                  "add a channel attacker, e.g. '{agents: [1], kind: ghost, count: 5}' "
                  "(sim/attacker.h; repeatable)");
  cmd->add_option("--feature-frame", flags->feature_frame,
                  "the frame a sender encodes its feature map in: ego (its sweep moved into the "
                  "ego's believed frame first, as OpenCOOD's proj_first; default) or sender (its "
                  "own, warped whole by the ego)")
      ->check(OneOf({"ego", "sender"}));
  cmd->add_option("--calibrate-at", flags->calibrate_at,
                  "delayed messages: capture (against the ego's boxes of their tick, carried "
                  "by its odometry; default) or arrival (against the ego's boxes of now)")
      ->check(OneOf({"capture", "arrival"}));
  cmd->add_option("--defence", flags->defence,
                  "against faulty senders: off, reject (refuse contradicted senders), drop "
                  "(drop contradicted boxes and points), both (default)");
  cmd->add_option("--defence-config", flags->defence_config,
                  "defence thresholds as YAML, e.g. '{reject_box_fraction: 0.3}' "
                  "(pipeline/cooperative/defence.h)");
  cmd->add_option("--tcm-sampler", flags->tcm_sampler,
                  "codiff's sampler (default: the weights'): ddim | ddpm")
      ->check(OneOf({"ddim", "ddpm"}));
  cmd->add_option("--tcm-steps", flags->tcm_steps, "codiff's sampling steps k")
      ->check(IntAtLeast(1));
  cmd->add_option("--tcm-start", flags->tcm_start,
                  "codiff's t_start: the base latent is noised to this step")
      ->check(IntAtLeast(0));
  cmd->add_option("--tcm-base", flags->tcm_base,
                  "the base fusion codiff corrects (default: the weights'): all (AttFuse over "
                  "every agent) | observed (over the agents whose sweep observed the cell)")
      ->check(OneOf({"all", "observed"}));
  cmd->add_option("--out", flags->out, "write PREFIX.json");
  cmd->callback([flags] { RunRun(*flags); });
}

}  // namespace codiff::tools
