#pragma once
// One experiment, typed: the scenario and its episodes, the channel's overrides, the methods ×
// aligners × noise levels with their weights, codiff's sampling. `codiff run` fills one from its
// flags, a sweep job is its sweep's base spec with the job's scenario, seed, delay and variant
// (sweep.h), and RunEpisodes (run_episodes.h) is the one way a spec runs:
//
//   RunSpec spec;
//   spec.scenario = "scenarios/intersection.yaml";
//   spec.seeds = {21, 22, 23};
//   spec.cooperative.methods = {"none", "late", "codiff"};
//   spec.cooperative.calibration.tau2 = 3.0;
//   spec.models.detector = "models/pointpillars_cpu.pt";  // or RunOptions::find_shipped
//   RunOutcome outcome = RunEpisodes(spec, {});
//
// Every setting is a field here or in the runner's CooperativeConfig inside it, read and
// written under one YAML name (VisitSettings), validated once (Validate, and where it needs the
// scenario or the weights, RunEpisodes). Unset optionals keep the scenario's or the weights'
// own value.

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/cooperative/runner.h"
#include "sim/attacker.h"

namespace codiff::pipeline {

/// The weights a run loads. Empty: the shipped file of that name (RunOptions::find_shipped).
struct ModelFiles {
  std::string detector;  ///< "": the shipped pointpillars_cpu.pt (one must exist)
  /// Early fusion's weights, trained on fused sweeps. "": the shipped pointpillars_early.pt if
  /// present, else the detector on the merged sweeps.
  std::string early;
  /// method -> weights from `codiff train fusion|tcm`; a method without an entry runs on the
  /// entry of the method it ablates (codiff-base on codiff's), else the shipped
  /// fusion_METHOD.pt, else the detector's weights zero-shot (a method with learnt layers has
  /// none).
  std::map<std::string, std::string> fusion;
};

/// codiff's Time Calibration Module at run time; unset keeps what the weights were trained with.
struct TcmSettings {
  std::optional<std::string> sampler;  ///< ddim | ddpm
  std::optional<int> steps;            ///< k >= 1
  std::optional<int> start;            ///< t_start >= 0, below the weights' T
  std::optional<std::string> base;     ///< all | observed: the base fusion codiff corrects
  bool any() const { return sampler || steps || start || base; }
  bool sampling() const { return sampler || steps || start; }
};

struct SpecSource;

struct RunSpec {
  std::string scenario;  ///< the scenario YAML
  /// One episode per seed, named by it and pooled, with episode-bootstrap intervals; empty: one
  /// episode with the scenario's own seed.
  std::vector<std::int64_t> seeds;
  std::optional<int> frames;        ///< ticks per episode (unset: the scenario's)
  int scan_every = 1;               ///< evaluate every N-th tick
  int threads = 2;                  ///< libtorch threads
  std::optional<double> delay_ms;   ///< fixed delay of every message (unset: the channel's)
  std::optional<double> link_mbps;  ///< Mbit/s of each link (0: none; unset: the channel's)
  std::vector<sim::AttackerConfig> attackers;  ///< added to the scenario's channel
  ModelFiles models;
  CooperativeConfig cooperative;  ///< methods, aligners, noise levels, calibration, defence
  TcmSettings tcm;

  /// Every setting but the scenario, the seeds and the delay, under its YAML name: what a sweep
  /// file sets for all of its jobs and a variant changes for its own (sweep.h).
  template <class A>
  void VisitSettings(A* a) {
    a->Visit("frames", &frames);
    a->Visit("scan_every", &scan_every);
    a->Visit("threads", &threads);
    a->Visit("link_mbps", &link_mbps);
    a->Visit("attackers", &attackers);
    a->Visit("weights", &models.detector);
    a->Visit("early_weights", &models.early);
    a->Visit("fusion_weights", &models.fusion);
    a->Visit("methods", &cooperative.methods);
    a->Visit("aligners", &cooperative.aligners);
    a->Visit("noise", &cooperative.noise_levels);
    a->Visit("ego", &cooperative.ego);
    a->Visit("defence", &cooperative.defence);
    a->Visit("calibrate_at", &cooperative.calibrate_at);
    a->Visit("feature_frame", &cooperative.feature_frame);
    a->Visit("tau1", &cooperative.calibration.tau1);
    a->Visit("tau2", &cooperative.calibration.tau2);
    a->Visit("min_matches", &cooperative.calibration.min_matches);
    a->Visit("similarity", &cooperative.calibration.similarity);
    a->Visit("edge_similarity", &cooperative.calibration.edge_similarity);
    a->Visit("tcm_sampler", &tcm.sampler);
    a->Visit("tcm_steps", &tcm.steps);
    a->Visit("tcm_start", &tcm.start);
    a->Visit("tcm_base", &tcm.base);
  }
  /// The seed of each episode, in order: `seeds`, or one -1 (the scenario's own seed) when it is
  /// empty.
  std::vector<std::int64_t> EpisodeSeeds() const {
    return seeds.empty() ? std::vector<std::int64_t>{-1} : seeds;
  }

  template <class A>
  void Serialize(A* a) {
    a->Visit("scenario", &scenario);
    a->Visit("seeds", &seeds);
    a->Visit("delay_ms", &delay_ms);
    VisitSettings(a);
  }

  /// Checks what needs neither the scenario nor the weights: ranges, names, files that must
  /// exist, and that no setting is given that none of the run's methods or aligners reads.
  /// @throws codiff::Error naming the setting as `where` names it.
  void Validate(const SpecSource& where) const;
};

/// One episode per seed: each seed >= 0 and listed once. The one check of it, for a run's seeds
/// (RunSpec::Validate) and a sweep's (ValidateSweep). @throws codiff::Error "<what>: expected
/// seeds >= 0, got -1" or "<what>: seed 5 given twice (one episode per seed)".
void CheckSeeds(const std::vector<std::int64_t>& seeds, const std::string& what);

/// A fixed delay of every message must be shorter than the run of `frames` ticks of 100 ms: one
/// as long as the run would leave every sender silent (every method = ego-only). The one check
/// of it, for a run's delay_ms (RunEpisodes, once the scenario gives the frames) and for a
/// sweep's delays_ms on each scenario. @throws codiff::Error "<what>: expected less than the
/// run's F frames x 100 ms = X ms, got D ms" (also for NaN).
void CheckDelayShorterThanRun(double delay_ms, int frames, const std::string& what);

/// Whether `attacker` names the ego: the ego receives the others' messages and fuses none of its
/// own, so an attack there would change nothing and is refused (kEgoIsNoSender says why).
bool AttacksEgo(const sim::AttackerConfig& attacker, int ego);
inline constexpr const char* kEgoIsNoSender =
    "which receives the others' messages and fuses none of its own (an attacker there would "
    "change nothing)";

/// How errors name a spec's settings to the user who wrote them: as flags of `codiff run`, or
/// as fields of a YAML file.
struct SpecSource {
  std::string source;  ///< "codiff run flags", or "s.yaml: field 'variants[0]'"
  /// A setting (named by its YAML key) as the user wrote it: "--tcm-steps" for a flag, or
  /// "'variants[0].tcm_steps'" in a file.
  std::function<std::string(const std::string& key)> name;
  std::string field_prefix;  ///< "" for flags, "s.yaml: field " for a file
  /// "--tcm-steps", or "s.yaml: field 'variants[0].tcm_steps'": what starts an error message.
  std::string operator()(const std::string& key) const;

  /// Fields of `file`, under `prefix` ("" at the top level, "variants[0]" in a variant).
  static SpecSource Yaml(const std::string& file, const std::string& prefix = "");
};

}  // namespace codiff::pipeline
