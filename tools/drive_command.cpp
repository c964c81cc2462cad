// codiff drive <scene.yaml> [--seeds 1,2,...] [--sources truth-all,truth-visible,none,late/pcm]
//              [--weights FILE] [--fusion-weights METHOD=FILE] [--noise S] [--delay MS]
//              [--attack YAML] [--defence POLICY] [--threads N] [--out PREFIX]
// The closed loop (pipeline/drive/episode.h): per seed and perception source, one episode of a
// pre-crash scene (scenarios/drive/) whose ego is driven by the planner from what the source
// perceives; SUMO counts the collisions. Prints the collision rate with its Wilson interval, the
// driving metrics and the closed-loop AP per source; writes PREFIX.json.
#include <algorithm>
#include <cstdio>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "pipeline/drive/episode.h"
#include "pipeline/drive/report.h"
#include "pipeline/run/run_episodes.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/progress.h"
#include "tools/commands.h"
#include "tools/flags.h"

namespace codiff::tools {

namespace {

struct DriveFlags {
  std::string scenario;
  std::vector<std::int64_t> seeds;
  std::vector<std::string> sources{"truth-all", "truth-visible", "none", "late"};
  std::string weights;
  std::vector<std::string> fusion_weights;  ///< METHOD=FILE
  double noise = 0.0;
  std::optional<double> delay_ms;
  std::vector<std::string> attacks;
  std::string defence;
  int threads = 2;
  std::optional<int> frames;
  std::string video;  ///< a folder for one bird's-eye video per episode
  std::string out;
};

// The cooperative run the method sources share: their methods and aligners, one noise level.
std::optional<pipeline::RunSpec> RunSpecOf(
    const DriveFlags& flags, const std::vector<pipeline::drive::PerceptionSource>& sources) {
  pipeline::RunSpec spec;
  spec.scenario = flags.scenario;
  spec.models.detector = flags.weights;
  spec.threads = flags.threads;
  spec.delay_ms = flags.delay_ms;
  spec.cooperative.noise_levels = {flags.noise};
  spec.cooperative.methods.clear();
  spec.cooperative.aligners.clear();
  for (const auto& s : sources) {
    if (s.kind != pipeline::drive::PerceptionSource::Kind::kMethod) continue;
    auto& methods = spec.cooperative.methods;
    auto& aligners = spec.cooperative.aligners;
    if (std::find(methods.begin(), methods.end(), s.method) == methods.end()) {
      methods.push_back(s.method);
    }
    if (std::find(aligners.begin(), aligners.end(), s.aligner) == aligners.end()) {
      aligners.push_back(s.aligner);
    }
  }
  if (spec.cooperative.methods.empty()) return std::nullopt;
  for (const std::string& entry : flags.fusion_weights) {
    const std::size_t eq = entry.find('=');
    if (eq == std::string::npos) {
      throw MakeError("--fusion-weights: expected METHOD=FILE, got '", entry, "'");
    }
    spec.models.fusion[entry.substr(0, eq)] = entry.substr(eq + 1);
  }
  for (const std::string& attack : flags.attacks) {
    spec.attackers.push_back(
        config::ReadConfigText<sim::AttackerConfig>(attack, "--attack '" + attack + "'"));
  }
  if (!flags.defence.empty()) spec.cooperative.defence.policy = flags.defence;
  return spec;
}

void RunDrive(const DriveFlags& flags) {
  pipeline::CheckSeeds(flags.seeds, "--seeds");
  std::vector<pipeline::drive::PerceptionSource> sources;
  std::set<std::string> named;
  for (const std::string& text : flags.sources) {
    sources.push_back(pipeline::drive::ParseSource(text, "--sources"));
    if (!named.insert(sources.back().Name()).second) {
      throw MakeError("--sources: '", text, "' is listed twice");
    }
  }
  sim::Scenario scenario = sim::LoadScenario(flags.scenario);
  if (!scenario.drive.enabled()) {
    throw MakeError(flags.scenario,
                    ": 'drive.typology': not set (codiff drive runs a "
                    "closed-loop scene, e.g. scenarios/drive/crossing.yaml)");
  }
  if (flags.frames) scenario.frames = *flags.frames;
  sim::Validate(scenario);
  if (!flags.out.empty()) CheckWritable(flags.out + ".json");
  std::unique_ptr<pipeline::LoadedRun> run;
  std::string weights = "none (oracle sources only)";
  if (const std::optional<pipeline::RunSpec> spec = RunSpecOf(flags, sources)) {
    pipeline::RunOptions options;
    options.find_shipped = ShippedWeightsForRun;
    options.where.source = "codiff drive flags";
    options.where.name = [](const std::string& key) -> std::string {
      static const std::map<std::string, std::string> kFlags{
          {"methods", "--sources"},  {"aligners", "--sources"},
          {"noise", "--noise"},      {"delay_ms", "--delay"},
          {"weights", "--weights"},  {"fusion_weights", "--fusion-weights"},
          {"attackers", "--attack"}, {"defence", "--defence"},
          {"threads", "--threads"}};
      const auto it = kFlags.find(key.substr(0, key.find('.')));
      return it != kFlags.end() ? it->second : key;
    };
    run = std::make_unique<pipeline::LoadedRun>(*spec, options, &scenario);
    run->runner().HoldTicks();
    weights = run->Outcome("").description;
  }
  const std::vector<std::int64_t> seeds =
      flags.seeds.empty() ? std::vector<std::int64_t>{scenario.random_seed} : flags.seeds;
  std::vector<pipeline::drive::EpisodeResult> episodes;
  ProgressBar progress("drive", static_cast<std::int64_t>(seeds.size() * sources.size()));
  const sim::Scenario& driven = run ? run->scenario() : scenario;
  for (const std::int64_t seed : seeds) {
    for (const auto& source : sources) {
      const bool method = source.kind == pipeline::drive::PerceptionSource::Kind::kMethod;
      pipeline::drive::DriveOptions options;
      if (!flags.video.empty()) {
        std::string name = source.Name();
        std::replace(name.begin(), name.end(), '/', '_');
        options.video = flags.video + "/" + name + "_" + std::to_string(seed) + ".avi";
      }
      episodes.push_back(
          pipeline::drive::RunEpisode(driven, seed, source, method ? run.get() : nullptr, options));
      progress.Update(static_cast<std::int64_t>(episodes.size()));
    }
  }
  progress.Finish();
  const pipeline::EvalOptions eval = run ? run->runner().ReportOptions() : pipeline::EvalOptions{};
  std::string seed_list;
  for (const std::int64_t s : seeds)
    seed_list += (seed_list.empty() ? "" : ",") + std::to_string(s);
  const pipeline::drive::DriveReport report = pipeline::drive::MakeDriveReport(
      std::move(episodes), eval,
      "scene " + scenario.name + " (" + scenario.drive.typology + ") seeds " + seed_list +
          "; noise " + config::FormatDouble(flags.noise) + "; " + weights,
      {{"scenario", flags.scenario},
       {"seeds", seed_list},
       {"noise", config::FormatDouble(flags.noise)}});
  std::printf("%s", report.Table().c_str());
  if (!flags.out.empty()) {
    WriteFileAtomically(flags.out + ".json", report.Json());
    std::printf("wrote %s.json\n", flags.out.c_str());
  }
}

}  // namespace

void AddDriveCommand(CLI::App* app) {
  auto flags = std::make_shared<DriveFlags>();
  CLI::App* cmd = app->add_subcommand(
      "drive",
      "Closed loop: a planner drives the ego from what a perception source sees; SUMO "
      "counts the crashes");
  cmd->add_option("scenario", flags->scenario, "a closed-loop scene (scenarios/drive/*.yaml)")
      ->required();
  cmd->add_option("--seeds", flags->seeds,
                  "one episode per seed and source (default: the "
                  "scene's random_seed)")
      ->delimiter(',')
      ->check(Seed());
  cmd->add_option("--sources", flags->sources,
                  "what the planner sees: truth-all (the oracle), truth-visible, none "
                  "(ego-only), METHOD or METHOD/ALIGNER of codiff run's (default: "
                  "truth-all,truth-visible,none,late)")
      ->delimiter(',');
  cmd->add_option("--weights", flags->weights, "detector weights (default: the shipped ones)");
  cmd->add_option("--fusion-weights", flags->fusion_weights,
                  "METHOD=FILE: a feature method's weights (default: the shipped ones)");
  cmd->add_option("--noise", flags->noise, "pose noise sigma_t m = sigma_r deg (default 0)")
      ->check(NonNegativeReal());
  AddOptional(cmd, "--delay", &flags->delay_ms, "fixed delay in ms (default: the scene's)")
      ->check(NonNegativeReal());
  cmd->add_option("--attack", flags->attacks, "add a channel attacker (as codiff run's)");
  cmd->add_option("--defence", flags->defence, "off | reject | drop | both (default both)");
  cmd->add_option("--threads", flags->threads, "libtorch threads")->check(IntAtLeast(1));
  AddOptional(cmd, "--frames", &flags->frames, "ticks per episode at most")->check(IntAtLeast(1));
  cmd->add_option("--video", flags->video,
                  "write a bird's-eye video per episode into this folder (SOURCE_SEED.avi; a "
                  "collision's frame also as SOURCE_SEED.avi.png)");
  cmd->add_option("--out", flags->out, "write PREFIX.json");
  cmd->callback([flags] { RunDrive(*flags); });
}

}  // namespace codiff::tools
