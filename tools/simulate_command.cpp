// codiff simulate <scenario.yaml> --out DIR [--frames N] [--split train|validate|test]
//                 [--binary-pcd] [--seed S]
// Writes an OPV2V-format cooperative dataset (pipeline/opv2v.h); resumable.
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>

#include "lidar/lidar_world.h"
#include "pipeline/frames.h"
#include "pipeline/opv2v.h"
#include "sim/base/progress.h"
#include "sim/scenario.h"
#include "sim/traffic.h"
#include "tools/commands.h"
#include "tools/flags.h"

namespace codiff::tools {

namespace {

struct SimulateFlags {
  std::string scenario;
  std::string out;
  int frames = -1;
  std::string split = "train";
  bool binary_pcd = false;
  std::int64_t seed = -1;
};

// The scenario with --frames and --seed over it, validated.
sim::Scenario SimulatedScenario(const SimulateFlags& flags) {
  sim::Scenario scenario = sim::LoadScenario(flags.scenario);
  if (flags.frames >= 0) scenario.frames = flags.frames;
  if (flags.seed >= 0) scenario.random_seed = flags.seed;
  sim::Validate(scenario);
  return scenario;
}

// Frames left as an earlier run wrote them, frames found damaged and written again, and the time
// spent scanning and writing.
struct SimulateCounts {
  int skipped = 0, damaged = 0;
  double scan_seconds = 0.0;
};

// Scans and writes the tick's frame unless an earlier run wrote it completely.
void SimulateFrame(const sim::WorldState& world, lidar::LidarWorld* lidar,
                   pipeline::Opv2vWriter* writer, SimulateCounts* counts) {
  std::vector<int> ids;
  for (const sim::Agent& agent : world.agents) ids.push_back(agent.id);
  const pipeline::FrameState state = writer->Check(world.tick, ids);
  if (state == pipeline::FrameState::kComplete) {
    ++counts->skipped;  // resumed: this frame was written by an earlier run
    return;
  }
  counts->damaged += state == pipeline::FrameState::kDamaged;
  const auto scan_start = std::chrono::steady_clock::now();
  lidar->Update(world);
  std::vector<lidar::PointCloud> clouds;
  for (const sim::Agent& agent : world.agents) clouds.push_back(lidar->Scan(world, agent));
  writer->Write(pipeline::MakeFrame(world, std::move(clouds)));
  counts->scan_seconds +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - scan_start).count();
}

// The progress bar's note: how many frames were resumed and how many redone.
std::string ProgressNote(const SimulateCounts& counts) {
  std::string note = counts.skipped > 0 ? std::to_string(counts.skipped) + " resumed" : "";
  if (counts.damaged > 0)
    note += (note.empty() ? "" : ", ") + std::to_string(counts.damaged) + " damaged, redone";
  return note;
}

// Prints the frames written, the speed and the size of the agent files.
void PrintSimulateSummary(const SimulateFlags& flags, const sim::Scenario& scenario,
                          const SimulateCounts& counts, std::uint64_t bytes, double seconds) {
  const int agents = static_cast<int>(scenario.agents.connected_vehicles + scenario.rsus.size());
  const int written = scenario.frames - counts.skipped;
  std::printf(
      "frames %d (%d written, %d already complete)  agents %d  %.2f frames/s  "
      "(scan+write %.2f s)\n",
      scenario.frames, written, counts.skipped, agents, scenario.frames / seconds,
      counts.scan_seconds);
  if (counts.damaged > 0) {
    std::printf(
        "%d frames found damaged on disk (missing, truncated or altered files) were "
        "written again\n",
        counts.damaged);
  }
  std::printf("%.1f MB in agent files, %.2f MB per agent-frame (%s PCD)\n", bytes / 1e6,
              bytes / 1e6 / (static_cast<double>(scenario.frames) * agents),
              flags.binary_pcd ? "binary" : "ascii");
}

void RunSimulate(const SimulateFlags& flags) {
  const sim::Scenario scenario = SimulatedScenario(flags);
  pipeline::Opv2vOptions options;
  options.binary_pcd = flags.binary_pcd;
  pipeline::Opv2vWriter writer(flags.out, flags.split, scenario, options);

  sim::Traffic traffic(scenario);
  lidar::LidarWorld lidar(scenario, traffic.roads(), traffic.seed());
  std::printf("scenario %s  seed %lld  frames %d  -> %s\n", scenario.name.c_str(),
              static_cast<long long>(traffic.seed()), scenario.frames,
              writer.scenario_dir().c_str());
  ProgressBar progress("simulate", scenario.frames);
  SimulateCounts counts;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < scenario.frames; ++i) {
    SimulateFrame(traffic.Step(), &lidar, &writer, &counts);
    progress.Update(i + 1, ProgressNote(counts));
  }
  progress.Finish();
  const std::uint64_t bytes = writer.WriteManifest(scenario.frames, traffic.seed());
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  PrintSimulateSummary(flags, scenario, counts, bytes, seconds);
  std::printf("wrote %s (manifest.json, data_protocol.yaml)\n", writer.scenario_dir().c_str());
}

}  // namespace

void AddSimulateCommand(CLI::App* app) {
  auto flags = std::make_shared<SimulateFlags>();
  CLI::App* cmd =
      app->add_subcommand("simulate", "Write an OPV2V-format cooperative dataset (resumable)");
  cmd->add_option("scenario", flags->scenario, "scenario YAML file")->required();
  cmd->add_option("--out", flags->out, "dataset root folder")->required();
  cmd->add_option("--frames", flags->frames, "frames to record (default: the scenario's)")
      ->check(IntAtLeast(1));
  cmd->add_option("--split", flags->split, "train | validate | test");
  cmd->add_flag("--binary-pcd", flags->binary_pcd, "binary PCD instead of OPV2V's ASCII");
  cmd->add_option("--seed", flags->seed, "random seed (default: the scenario's)")->check(Seed());
  cmd->callback([flags] { RunSimulate(*flags); });
}

}  // namespace codiff::tools
