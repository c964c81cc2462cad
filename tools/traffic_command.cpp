// codiff traffic <scenario.yaml> [--frames N] [--seed S] [--out FILE.jsonl]
// Runs the scenario's traffic and writes one JSON object per tick (sim/world_state_json.h).
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>

#include "sim/base/files.h"
#include "sim/base/progress.h"
#include "sim/scenario.h"
#include "sim/traffic.h"
#include "sim/traffic_stats.h"
#include "sim/world_state_json.h"
#include "tools/commands.h"
#include "tools/flags.h"

namespace codiff::tools {

namespace {

struct TrafficFlags {
  std::string scenario;
  int frames = -1;
  std::int64_t seed = -1;
  std::string out;
};

void RunTraffic(const TrafficFlags& flags) {
  sim::Scenario scenario = sim::LoadScenario(flags.scenario);
  if (flags.frames >= 0) scenario.frames = flags.frames;
  if (flags.seed >= 0) scenario.random_seed = flags.seed;
  sim::Validate(scenario);

  // Open outputs first: a bad --out fails before SUMO runs. Nothing appears under the final
  // names unless the whole run succeeds.
  std::unique_ptr<AtomicOutput> jsonl;
  std::unique_ptr<AtomicOutput> effective;
  if (!flags.out.empty() && flags.out != "-") {
    jsonl = std::make_unique<AtomicOutput>(flags.out);
    effective = std::make_unique<AtomicOutput>(flags.out + ".scenario.yaml");
    effective->stream() << sim::ToYaml(scenario);
  }
  std::ostream& out = jsonl ? jsonl->stream() : std::cout;

  std::fprintf(stderr, "scenario %s  seed %lld  frames %d  backend %s\n", scenario.name.c_str(),
               static_cast<long long>(scenario.random_seed), scenario.frames,
               scenario.sumo.backend.c_str());
  sim::Traffic traffic(scenario);
  std::fprintf(stderr, "network %s%s\nroutes  %s%s\n", traffic.inputs().net_file.c_str(),
               traffic.inputs().network_from_cache ? " (cached)" : "",
               traffic.inputs().route_file.c_str(),
               traffic.inputs().routes_from_cache ? " (cached)" : "");

  sim::TrafficStats stats(/*near_radius=*/100.0, scenario.agents.comm_range);
  ProgressBar progress("traffic", scenario.frames);
  for (int i = 0; i < scenario.frames; ++i) {
    const sim::WorldState& world = traffic.Step();
    out << sim::ToJsonLine(world) << '\n';
    stats.Add(world);
    progress.Update(i + 1, std::to_string(world.actors.size()) + " vehicles");
  }
  progress.Finish();
  out.flush();
  if (jsonl) {
    jsonl->Commit();
    effective->Commit();
  }
  std::fprintf(stderr, "%sagent replacements                  %d\n", stats.Report().c_str(),
               traffic.agent_selector().replacements());
  if (jsonl) std::fprintf(stderr, "wrote %s (+ .scenario.yaml)\n", flags.out.c_str());
}

}  // namespace

void AddTrafficCommand(CLI::App* app) {
  auto flags = std::make_shared<TrafficFlags>();
  CLI::App* cmd = app->add_subcommand("traffic", "Run a scenario's SUMO traffic; JSONL per tick");
  cmd->add_option("scenario", flags->scenario, "scenario YAML file")->required();
  cmd->add_option("--frames", flags->frames, "ticks to record (default: the scenario's frames)")
      ->check(IntAtLeast(1));
  cmd->add_option("--seed", flags->seed, "random seed (default: the scenario's random_seed)")
      ->check(Seed());
  cmd->add_option("--out", flags->out, "output JSONL file (default: stdout)");
  cmd->callback([flags] { RunTraffic(*flags); });
}

}  // namespace codiff::tools
