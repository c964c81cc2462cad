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
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/run/run_episodes.h"
#include "pipeline/tcm/tcm_config.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "tools/commands.h"
#include "tools/flags.h"

namespace codiff::tools {

namespace {

// What `codiff run` reads from its flags: the spec itself, bound field by field, and the flags
// whose text needs parsing before it is part of the spec.
struct RunCommandFlags {
  pipeline::RunSpec spec;
  std::optional<std::int64_t> seed;         ///< one episode of this seed: --seeds S
  std::vector<std::string> fusion_weights;  ///< METHOD=FILE
  std::vector<std::string> attacks;         ///< channel.attackers entries, as YAML flow mappings
  std::string defence;                      ///< DefenceConfig::policy, over --defence-config
  std::string defence_config;               ///< a YAML mapping of pipeline::DefenceConfig
  std::string out;
};

// Collects the names RunSpec::Serialize visits.
struct SettingNames {
  std::vector<std::string> names;
  template <class T>
  void Visit(const char* key, T*, config::Presence = config::Presence::kOptional) {
    names.emplace_back(key);
  }
};

// The flag that sets each of the spec's settings, for errors: every name RunSpec::Serialize
// visits, so that a new setting is named by its flag without a list to extend here ("--" and the
// name with '-' for '_', but for the few flags named otherwise). RequireFlagOfEverySetting checks
// that `codiff run` has each.
const std::map<std::string, std::string>& FlagOfSetting() {
  static const std::map<std::string, std::string> kRenamed{{"scenario", "scenario"},  // positional
                                                           {"delay_ms", "--delay"},
                                                           {"link_mbps", "--link"},
                                                           {"attackers", "--attack"},
                                                           {"defence", "--defence-config"}};
  static const std::map<std::string, std::string> kFlags = [] {
    SettingNames visited;
    pipeline::RunSpec().Serialize(&visited);
    std::map<std::string, std::string> flags;
    for (const std::string& key : visited.names) {
      std::string flag = "--" + key;
      std::replace(flag.begin(), flag.end(), '_', '-');
      const auto renamed = kRenamed.find(key);
      flags[key] = renamed != kRenamed.end() ? renamed->second : flag;
    }
    return flags;
  }();
  return kFlags;
}

// A setting added to the run spec without its flag is a mistake of this file, refused as codiff
// starts rather than named by a flag that is not there.
void RequireFlagOfEverySetting(CLI::App* cmd) {
  for (const auto& [key, flag] : FlagOfSetting()) {
    if (cmd->get_option_no_throw(flag) == nullptr) {
      throw std::logic_error("codiff run: the run spec's setting '" + key + "' has no flag " +
                             flag);
    }
  }
}

pipeline::SpecSource Flags() {
  pipeline::SpecSource where;
  where.source = "codiff run flags";
  where.name = [](const std::string& key) {
    // "fusion_weights.codiff": --fusion-weights codiff=...
    const std::size_t dot = key.find('.');
    const auto it = FlagOfSetting().find(key.substr(0, dot));
    const std::string flag = it != FlagOfSetting().end() ? it->second : key.substr(0, dot);
    return dot == std::string::npos ? flag : flag + " " + key.substr(dot + 1);
  };
  return where;
}

// The spec, once the flags whose text needs parsing are in it.
pipeline::RunSpec SpecOf(const RunCommandFlags& flags) {
  pipeline::RunSpec spec = flags.spec;
  if (flags.seed) {
    if (!spec.seeds.empty()) throw MakeError("--seeds: not with --seed");
    spec.seeds = {*flags.seed};
  }
  for (const std::string& entry : flags.fusion_weights) {
    const std::size_t eq = entry.find('=');
    const pipeline::MethodInfo* info = pipeline::FindCooperativeMethod(entry.substr(0, eq));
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
    spec.models.fusion[info->name] = entry.substr(eq + 1);
  }
  for (const std::string& attack : flags.attacks) {
    spec.attackers.push_back(
        config::ReadConfigText<sim::AttackerConfig>(attack, "--attack '" + attack + "'"));
  }
  if (!flags.defence_config.empty()) {
    spec.cooperative.defence =
        config::ReadConfigText<pipeline::DefenceConfig>(flags.defence_config, "--defence-config");
  }
  if (!flags.defence.empty()) spec.cooperative.defence.policy = flags.defence;
  return spec;
}

void RunRun(const RunCommandFlags& flags) {
  pipeline::RunOptions options;
  options.find_shipped = ShippedWeightsForRun;
  options.progress_bars = true;
  options.where = Flags();
  if (!flags.out.empty()) CheckWritable(flags.out + ".json");  // before the run, not after it
  const pipeline::RunOutcome outcome = pipeline::RunEpisodes(SpecOf(flags), options);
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
    WriteFileAtomically(flags.out + ".json", report.Json());
    std::printf("wrote %s.json\n", flags.out.c_str());
  }
}

}  // namespace

void AddRunCommand(CLI::App* app) {
  auto flags = std::make_shared<RunCommandFlags>();
  pipeline::RunSpec& spec = flags->spec;
  pipeline::CooperativeConfig& cooperative = spec.cooperative;
  pipeline::calib::CalibrationConfig& calibration = cooperative.calibration;
  CLI::App* cmd =
      app->add_subcommand("run", "Online cooperative detection: methods x aligners x noise");
  cmd->add_option("scenario", spec.scenario, "scenario YAML")->required();
  cmd->add_option("--weights", spec.models.detector,
                  "detector weights (default: the shipped ones)");
  cmd->add_option("--early-weights", spec.models.early,
                  "early fusion's weights, trained on fused sweeps (default: the shipped "
                  "models/pointpillars_early.pt if present, else --weights on the merged sweeps)");
  cmd->add_option("--fusion-weights", flags->fusion_weights,
                  "METHOD=FILE: a feature method's weights from `codiff train fusion` (default: "
                  "the shipped models/fusion_METHOD.pt if present, else the detector's, "
                  "zero-shot; repeatable)");
  AddOptional(cmd, "--frames", &spec.frames, "ticks to run")->check(IntAtLeast(1));
  AddOptional(cmd, "--seed", &flags->seed, "random seed (default: the scenario's)")->check(Seed());
  cmd->add_option("--seeds", spec.seeds,
                  "one episode per seed, pooled, with episode-bootstrap intervals")
      ->delimiter(',')
      ->check(Seed());
  cmd->add_option("--noise", cooperative.noise_levels, "pose-noise levels sigma_t m = sigma_r deg")
      ->delimiter(',');
  AddOptional(cmd, "--delay", &spec.delay_ms, "fixed delay in ms (default: the scenario's channel)")
      ->check(NonNegativeReal());
  AddOptional(cmd, "--link", &spec.link_mbps,
              "Mbit/s of each link: a message's age adds its size / bandwidth, and a sender "
              "sends one at a time (0: no link model; default: the scenario's channel)")
      ->check(NonNegativeReal());
  cmd->add_option("--methods", cooperative.methods,
                  "comma-separated, of " + pipeline::CooperativeMethodNames() +
                      " (pipeline/cooperative/methods.h), or NAME=FILE.pt: a TorchScript "
                      "method of your own")
      ->delimiter(',');
  cmd->add_option("--aligners", cooperative.aligners, "none, pcm, coalign, roco")
      ->delimiter(',')
      ->transform(Named<pipeline::calib::AlignerKind>());
  cmd->add_option("--ego", cooperative.ego, "agent id of the ego (default 0)");
  cmd->add_option("--scan-every", spec.scan_every, "evaluate every N-th tick")
      ->check(IntAtLeast(1));
  cmd->add_option("--tau2", calibration.tau2, "PCM candidate distance (m)")->check(PositiveReal());
  cmd->add_option("--min-matches", calibration.min_matches,
                  "PCM's and RoCo's fewest matched objects to calibrate a sender (default 3)")
      ->check(IntAtLeast(1));
  cmd->add_option("--tau1", calibration.tau1, "PCM minimum similarity of a kept match")
      ->check(NonNegativeReal());
  cmd->add_option("--edge-similarity", calibration.edge_similarity,
                  "PCM edge term: vector (heading-robust, default) | pose (the paper's Eq. 4)")
      ->check(OneOf(pipeline::calib::EdgeSimilarityNames()));
  cmd->add_option("--similarity", calibration.similarity,
                  "PCM similarity terms: both (default, Eq. 7) | edge | distance | nearest "
                  "(Eq. 3's nearest box, no similarity)")
      ->check(OneOf(pipeline::calib::SimilarityNames()));
  cmd->add_option("--threads", spec.threads, "libtorch threads")->check(IntAtLeast(1));
  cmd->add_option("--attack", flags->attacks,
                  "add a channel attacker, e.g. '{agents: [1], kind: ghost, count: 5}' "
                  "(sim/attacker.h; repeatable)");
  cmd->add_option("--feature-frame", cooperative.feature_frame,
                  "the frame a sender encodes its feature map in: ego (its sweep moved into the "
                  "ego's believed frame first, as OpenCOOD's proj_first; default) or sender (its "
                  "own, warped whole by the ego)")
      ->transform(Named<pipeline::FeatureFrame>());
  cmd->add_option("--calibrate-at", cooperative.calibrate_at,
                  "delayed messages: capture (against the ego's boxes of their tick, carried "
                  "by its odometry; default) or arrival (against the ego's boxes of now)")
      ->transform(Named<pipeline::calib::CalibrateAt>());
  cmd->add_option("--defence", flags->defence,
                  "against faulty senders: off, reject (refuse contradicted senders), drop "
                  "(drop contradicted boxes and points), both (default)");
  cmd->add_option("--defence-config", flags->defence_config,
                  "defence thresholds as YAML, e.g. '{reject_box_fraction: 0.3}' "
                  "(pipeline/cooperative/defence.h)");
  AddOptional(cmd, "--tcm-sampler", &spec.tcm.sampler,
              "codiff's sampler (default: the weights'): ddim | ddpm")
      ->check(OneOf(pipeline::tcm::Samplers()));
  AddOptional(cmd, "--tcm-steps", &spec.tcm.steps, "codiff's sampling steps k")
      ->check(IntAtLeast(1));
  AddOptional(cmd, "--tcm-start", &spec.tcm.start,
              "codiff's t_start: the base latent is noised to this step")
      ->check(IntAtLeast(0));
  AddOptional(cmd, "--tcm-base", &spec.tcm.base,
              "the base fusion codiff corrects (default: the weights'): all (AttFuse over "
              "every agent) | observed (over the agents whose sweep observed the cell)")
      ->check(OneOf(pipeline::tcm::BaseFusions()));
  cmd->add_option("--out", flags->out, "write PREFIX.json");
  RequireFlagOfEverySetting(cmd);
  cmd->callback([flags] { RunRun(*flags); });
}

}  // namespace codiff::tools
