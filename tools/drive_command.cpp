// codiff drive <scene.yaml> [--seeds 1,2,...] [--sources
// truth-all,truth-visible,blind,none,late/pcm]
//              [--weights FILE] [--fusion-weights METHOD=FILE] [--noise S] [--delay MS]
//              [--attack YAML] [--defence POLICY] [--threads N] [--frames N] [--video DIR]
//              [--open-loop]
//              [--out PREFIX]
// The closed loop (pipeline/drive/drive_study.h): per seed and perception source, one episode of
// a pre-crash scene (scenarios/drive/) whose ego the planner drives from what the source
// perceives; SUMO counts the collisions. Prints the collision rate with its Wilson interval, the
// driving metrics and the closed-loop AP per source; writes PREFIX.json.
#include <cstdio>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/drive/drive_study.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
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
  bool open_loop = false;
  std::string out;
};

// The flags, where a drive study names its settings.
pipeline::SpecSource Flags() {
  pipeline::SpecSource where;
  where.source = "codiff drive flags";
  where.name = [](const std::string& key) -> std::string {
    static const std::map<std::string, std::string> kFlags{
        {"sources", "--sources"},  {"methods", "--sources"},
        {"aligners", "--sources"}, {"seeds", "--seeds"},
        {"noise", "--noise"},      {"delay_ms", "--delay"},
        {"weights", "--weights"},  {"fusion_weights", "--fusion-weights"},
        {"attackers", "--attack"}, {"defence", "--defence"},
        {"threads", "--threads"}};
    const auto it = kFlags.find(key.substr(0, key.find('.')));
    return it != kFlags.end() ? it->second : key;
  };
  return where;
}

pipeline::drive::DriveStudySpec SpecOf(const DriveFlags& flags) {
  pipeline::drive::DriveStudySpec spec;
  spec.scenario = flags.scenario;
  spec.seeds = flags.seeds;
  spec.sources = flags.sources;
  spec.frames = flags.frames;
  spec.video = flags.video;
  spec.open_loop = flags.open_loop;
  spec.progress_bars = true;
  pipeline::RunSpec& run = spec.run;
  run.models.detector = flags.weights;
  run.threads = flags.threads;
  run.delay_ms = flags.delay_ms;
  run.cooperative.noise_levels = {flags.noise};
  for (const std::string& entry : flags.fusion_weights) {
    const std::size_t eq = entry.find('=');
    if (eq == std::string::npos) {
      throw MakeError("--fusion-weights: expected METHOD=FILE, got '", entry, "'");
    }
    run.models.fusion[entry.substr(0, eq)] = entry.substr(eq + 1);
  }
  for (const std::string& attack : flags.attacks) {
    run.attackers.push_back(
        config::ReadConfigText<sim::AttackerConfig>(attack, "--attack '" + attack + "'"));
  }
  if (!flags.defence.empty()) run.cooperative.defence.policy = flags.defence;
  return spec;
}

void RunDrive(const DriveFlags& flags) {
  if (!flags.out.empty()) CheckWritable(flags.out + ".json");
  pipeline::RunOptions options;
  options.find_shipped = ShippedWeightsForRun;
  options.where = Flags();
  const pipeline::drive::DriveReport report =
      pipeline::drive::RunDriveStudy(SpecOf(flags), options);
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
                  "(ego-only), METHOD or METHOD/ALIGNER of codiff run's; METHOD+late/ALIGNER: "
                  "a feature or early method inside the detector's grid, late fusion's boxes "
                  "beyond it (default: truth-all,truth-visible,none,late)")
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
  cmd->add_flag("--open-loop", flags->open_loop,
                "also watch each seed with the ego SUMO-driven: each method's open-loop AP "
                "(oAP50) beside its closed-loop one");
  cmd->add_option("--out", flags->out, "write PREFIX.json");
  cmd->callback([flags] { RunDrive(*flags); });
}

}  // namespace codiff::tools
