#include "pipeline/run/run_episodes.h"

#include <algorithm>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>

#include "pipeline/cooperative/methods.h"
#include "pipeline/cooperative/runner.h"
#include "pipeline/cooperative/torchscript_method.h"
#include "pipeline/frame_source.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/messages.h"
#include "sim/attacker.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/progress.h"

namespace codiff::pipeline {

namespace {

// The spec's scenario (or `given`) with the spec's overrides of frames and channel, validated.
sim::Scenario ScenarioOf(const RunSpec& spec, const SpecSource& where, const sim::Scenario* given) {
  sim::Scenario scenario = given != nullptr ? *given : sim::LoadScenario(spec.scenario);
  if (spec.frames) scenario.frames = *spec.frames;
  if (spec.delay_ms) {
    CheckDelayShorterThanRun(*spec.delay_ms, scenario.frames, where("delay_ms"));
    scenario.channel.delay = *spec.delay_ms > 0 ? "fixed" : "none";
    scenario.channel.delay_ms = *spec.delay_ms;
  }
  if (spec.link_mbps) scenario.channel.link_mbps = *spec.link_mbps;
  for (const sim::AttackerConfig& a : scenario.channel.attackers) {
    if (AttacksEgo(a, spec.cooperative.ego)) {  // the scenario's own (the spec's are checked)
      throw MakeError(spec.scenario, ": 'channel.attackers': agent ", spec.cooperative.ego,
                      " is the ego of this run, ", kEgoIsNoSender);
    }
  }
  for (const sim::AttackerConfig& a : spec.attackers) scenario.channel.attackers.push_back(a);
  sim::Validate(scenario);
  CheckDelayFits(sim::Channel(scenario.channel), scenario.frames, spec.scenario);
  return scenario;
}

// `name` as shipped, or "" (nothing is shipped without a finder).
std::string Shipped(const RunOptions& options, const std::string& name) {
  return options.find_shipped ? options.find_shipped(name) : "";
}

// The weights a run loads, each file once: methods on the same file share its encoder pass.
struct Models {
  std::string detector_file;
  std::unique_ptr<Detector> detector;
  std::string early_file;
  std::unique_ptr<Detector> early;  ///< null: the detector runs the merged sweeps
  std::map<std::string, std::unique_ptr<Detector>> fusion_by_file;  ///< each file loaded once
  std::map<std::string, const Detector*> feature;                   ///< method -> its weights
  std::map<std::string, std::string> fusion_used;  ///< method -> the weights it runs
  const Detector* sampling = nullptr;              ///< the weights whose TCM samples
  std::string fusion_description;
};

void LoadDetectors(const RunSpec& spec, const RunOptions& options, const sim::Scenario& scenario,
                   Models* m) {
  m->detector_file =
      spec.models.detector.empty() ? Shipped(options, "pointpillars_cpu.pt") : spec.models.detector;
  if (m->detector_file.empty()) {
    throw MakeError(options.where("weights"), ": not given, and no shipped weights were found");
  }
  // Read as any method's weights (layers attached) so that a method's file is refused below by
  // what it was trained for, with the key to give it under.
  m->detector = std::make_unique<Detector>(fusion::LoadMethodWeights(m->detector_file));
  RequireKnownClasses(m->detector->config(), scenario, m->detector_file);
  // A feature method's weights are given with fusion_weights, where their method is checked.
  const auto single_agent = [&options](const Detector& d, const std::string& file,
                                       const char* key) {
    const std::string& trained_for = d.config().trained_for;
    if (!d.config().single_agent()) {
      throw MakeError(options.where(key), ": ", file, " holds weights trained for '", trained_for,
                      "', not a single-agent detector's (give them as ",
                      options.where.name("fusion_weights"), " ", trained_for, "=FILE)");
    }
  };
  single_agent(*m->detector, m->detector_file, "weights");
  // Early fusion's own weights (trained on fused sweeps), when shipped or given and asked for.
  m->early_file =
      spec.models.early.empty() ? Shipped(options, "pointpillars_early.pt") : spec.models.early;
  const std::vector<std::string>& methods = spec.cooperative.methods;
  if (std::find(methods.begin(), methods.end(), "early") != methods.end() &&
      !m->early_file.empty()) {
    m->early = std::make_unique<Detector>(fusion::LoadMethodWeights(m->early_file));
    RequireKnownClasses(m->early->config(), scenario, m->early_file);
    single_agent(*m->early, m->early_file, "early_weights");
  }
}

// The weights file of a feature method: given for it, given for the method it ablates, shipped,
// or "" (zero-shot on the detector's weights).
std::string FusionFile(const RunSpec& spec, const RunOptions& options, const MethodInfo& info) {
  const std::map<std::string, std::string>& given = spec.models.fusion;
  const std::string& trained = info.trained_for();
  if (const auto it = given.find(info.name); it != given.end()) return it->second;
  if (const auto it = given.find(trained); it != given.end()) return it->second;
  return Shipped(options, "fusion_" + trained + ".pt");
}

// The TCM's run-time settings on the weights a TCM method runs on; what only the weights can
// refuse (t_start past their T) is named as the user gave it.
void ApplyTcm(const RunSpec& spec, const SpecSource& where, const MethodInfo& info,
              Detector* weights, const std::string& file, Models* m) {
  if (!fusion::UsesTcm(info.name)) return;
  fusion::SetTcmBase(weights, spec.tcm.base.value_or(""));
  if (!fusion::SamplesTcm(info.name)) {
    m->fusion_description +=
        " (TCM base: " + spec.tcm.base.value_or(weights->config().tcm.base) + ")";
    return;
  }
  m->sampling = weights;
  try {
    fusion::SetTcmSampling(weights, spec.tcm.sampler.value_or(""), spec.tcm.steps.value_or(-1),
                           spec.tcm.start.value_or(-1));
  } catch (const Error& e) {
    const char* key = spec.tcm.start ? "tcm_start" : spec.tcm.steps ? "tcm_steps" : "tcm_sampler";
    throw MakeError(where(key), ": not for the weights ", file, " (", e.what(), ")");
  }
  m->fusion_description += " (TCM: " + fusion::DescribeTcmSampling(*weights) + ")";
}

void LoadFusionWeights(const RunSpec& spec, const RunOptions& options, Models* m) {
  for (const std::string& method : spec.cooperative.methods) {
    const MethodInfo& info = *FindCooperativeMethod(method);
    if (info.message != MessageKind::kFeatures) continue;
    const std::string file = FusionFile(spec, options, info);
    const std::string& trained = info.trained_for();
    if (file.empty() && info.learnt) {
      throw MakeError(options.where("methods"), ": ", method,
                      " has learnt fusion layers and no weights: give ",
                      options.where.name("fusion_weights"), " ", trained, "=FILE (",
                      fusion::TrainingCommand(trained), ")");
    }
    if (file.empty()) {
      m->fusion_description += "; " + method + " zero-shot on the detector's weights";
      m->fusion_used[method] = "none (zero-shot: " + m->detector_file + ")";
      continue;
    }
    std::unique_ptr<Detector>& owned = m->fusion_by_file[file];
    if (owned == nullptr) owned = std::make_unique<Detector>(fusion::LoadMethodWeights(file));
    Detector* loaded = owned.get();
    if (loaded->config().trained_for != trained) {
      throw MakeError(file, ": weights trained for '", loaded->config().trained_for,
                      "', given for '", method, "'",
                      trained != method ? " (which runs on " + trained + "'s weights)" : "");
    }
    m->feature[method] = loaded;
    m->fusion_used[method] = file;
    m->fusion_description += "; " + method + " weights " + file;
    ApplyTcm(spec, options.where, info, loaded, file, m);
  }
}

// A link too slow for the run would leave its senders silent, as a delay as long as the run.
void CheckLinkFits(const RunSpec& spec, const SpecSource& where, const sim::Scenario& scenario,
                   const CooperativeRunner& runner) {
  if (scenario.channel.link_mbps <= 0 || runner.HistoryTicks() < scenario.frames) return;
  throw MakeError(spec.link_mbps ? where("link_mbps") : spec.scenario + ": 'channel.link_mbps'",
                  ": at ", scenario.channel.link_mbps, " Mbit/s a message can be ",
                  runner.HistoryTicks(),
                  " frames old when it arrives, which does not fit in the "
                  "run's ",
                  scenario.frames, " frames (a faster link, or more --frames)");
}

// Each seed's episode through the runner; the sources' descriptions, joined.
std::string RunSeeds(const RunSpec& spec, const RunOptions& options, const sim::Scenario& scenario,
                     CooperativeRunner* runner) {
  const std::vector<std::int64_t> seeds = spec.EpisodeSeeds();
  std::string sources;
  for (const std::int64_t seed : seeds) {
    // One libsumo simulation at a time: each episode's ends before the next one starts.
    // With scan_every N the ticks a delayed message comes from are scanned too (as history).
    SimulatedFrames source(scenario, seed, spec.scan_every, runner->HistoryTicks());
    if (!spec.seeds.empty()) runner->BeginEpisode(std::to_string(seed));
    sources += (sources.empty() ? "" : " + ") + source.Describe();
    std::optional<ProgressBar> progress;
    if (options.progress_bars) {
      progress.emplace(seeds.size() > 1 ? "run seed " + std::to_string(seed) : "run",
                       source.size());
    }
    std::int64_t done = 0;
    while (std::optional<CooperativeFrame> frame = source.Next()) {
      const bool evaluated = !frame->history_only;
      runner->Process(std::move(*frame));
      if (evaluated && progress) progress->Update(++done);
    }
    if (progress) progress->Finish();
  }
  return sources;
}

// What the report prints beside its numbers: sources, channel, attackers, defence, weights.
std::string Describe(const std::string& sources, const sim::Scenario& scenario,
                     const CooperativeConfig& config, const Models& m) {
  const sim::ChannelConfig& c = scenario.channel;
  char channel[200];
  std::snprintf(
      channel, sizeof(channel), "; channel %s %s noise, delay %s %g ms, loss %g%s", c.mode.c_str(),
      c.noise.c_str(), c.delay.c_str(), c.delay_ms, c.loss,
      c.link_mbps > 0 ? (", link " + config::FormatDouble(c.link_mbps) + " Mbit/s").c_str() : "");
  std::string attackers;
  for (const sim::AttackerConfig& a : c.attackers) {
    attackers += "; attacker " + sim::DescribeAttacker(a);
  }
  return sources + channel + attackers + "; defence " + config.defence.policy + "; weights " +
         m.detector_file + (m.early ? "; early-fusion weights " + m.early_file : "") +
         m.fusion_description;
}

// The runner's settings, then the run's own: scenario, seeds, frames, weights, TCM.
std::vector<std::pair<std::string, std::string>> SettingsOf(const RunSpec& spec,
                                                            const sim::Scenario& scenario,
                                                            const CooperativeRunner& runner,
                                                            const Models& m) {
  std::vector<std::pair<std::string, std::string>> settings = runner.Settings();
  std::string seed_list;
  for (const std::int64_t seed : spec.EpisodeSeeds()) {
    seed_list +=
        (seed_list.empty() ? "" : ",") + std::to_string(seed < 0 ? scenario.random_seed : seed);
  }
  settings.insert(settings.end(), {{"scenario", spec.scenario},
                                   {"seeds", seed_list},
                                   {"frames", std::to_string(scenario.frames)},
                                   {"scan_every", std::to_string(spec.scan_every)},
                                   {"threads", std::to_string(spec.threads)},
                                   {"weights", m.detector_file},
                                   {"early_weights", m.early ? m.early_file : "none"}});
  for (const auto& [method, file] : m.fusion_used) {
    settings.emplace_back("fusion_weights." + method, file);
  }
  if (m.sampling != nullptr) {
    settings.emplace_back("tcm_sampling", fusion::DescribeTcmSampling(*m.sampling));
    settings.emplace_back("tcm_fallbacks", std::to_string(fusion::TcmFallbacks(*m.sampling)));
  }
  return settings;
}

}  // namespace

struct LoadedRun::Parts {
  RunSpec spec;
  sim::Scenario scenario;
  Models models;
  std::optional<CooperativeRunner> runner;
};

LoadedRun::LoadedRun(const RunSpec& given, const RunOptions& options, const sim::Scenario* scenario)
    : parts_(std::make_unique<Parts>()) {
  given.Validate(options.where);  // registers the TorchScript methods it names ("mine=mine.pt")
  RunSpec& spec = parts_->spec = given;  // which run, are scored and are reported as "mine"
  spec.cooperative.methods =
      ResolveMethodFiles(given.cooperative.methods, options.where("methods"));
  SetDetectorThreads(spec.threads);
  parts_->scenario = ScenarioOf(spec, options.where, scenario);
  Models& m = parts_->models;
  LoadDetectors(spec, options, parts_->scenario, &m);
  LoadFusionWeights(spec, options, &m);
  parts_->runner.emplace(*m.detector, parts_->scenario, spec.cooperative, m.early.get(), m.feature);
  CheckLinkFits(spec, options.where, parts_->scenario, *parts_->runner);
}

LoadedRun::~LoadedRun() = default;

CooperativeRunner& LoadedRun::runner() { return *parts_->runner; }

const sim::Scenario& LoadedRun::scenario() const { return parts_->scenario; }

RunOutcome LoadedRun::Outcome(const std::string& sources) const {
  const RunSpec& spec = parts_->spec;
  const Models& m = parts_->models;
  const CooperativeRunner& runner = *parts_->runner;
  RunOutcome outcome;
  outcome.tally = runner.tally();
  outcome.options = runner.ReportOptions();
  outcome.description = Describe(sources, parts_->scenario, spec.cooperative, m);
  outcome.settings = SettingsOf(spec, parts_->scenario, runner, m);
  if (m.sampling != nullptr) outcome.tcm_fallbacks = fusion::TcmFallbacks(*m.sampling);
  // One file can serve several roles (early fusion on the detector's weights): listed once.
  const auto read = [&outcome](const std::string& file) {
    if (std::find(outcome.files.begin(), outcome.files.end(), file) == outcome.files.end()) {
      outcome.files.push_back(file);
    }
  };
  read(spec.scenario), read(m.detector_file);
  if (m.early) read(m.early_file);
  for (const auto& [file, weights] : m.fusion_by_file) read(file);
  for (const std::string& method : spec.cooperative.methods) {
    if (const std::string file = TorchScriptMethodFile(method); !file.empty()) read(file);
  }
  return outcome;
}

RunOutcome RunEpisodes(const RunSpec& spec, const RunOptions& options) {
  LoadedRun run(spec, options);
  return run.Outcome(RunSeeds(spec, options, run.scenario(), &run.runner()));
}

}  // namespace codiff::pipeline
