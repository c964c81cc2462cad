// The C++ side of the streaming benchmark (tools/bench/stream_bench.py runs it beside the same
// loop in Python): step a scenario in memory (SUMO -> LiDAR, no files) and read every agent's x,
// y, z and intensity each tick. Prints the ticks, the seconds of the loop (the simulation's
// start excluded) and a checksum of the points read.
//
//   build/bench/stream_bench SCENARIO.yaml [--seed S] [--ticks N]
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <string>

#include "pipeline/frame_source.h"
#include "sim/base/error.h"
#include "sim/base/memory.h"
#include "sim/scenario.h"
#include "tools/flags.h"

int main(int argc, char** argv) {
  std::string scenario_file;
  std::int64_t seed = -1;
  int ticks = 20;
  CLI::App app{"Ticks per second of an in-memory scenario loop reading every agent's points",
               "stream_bench"};
  app.add_option("scenario", scenario_file, "scenario YAML file")->required();
  app.add_option("--seed", seed, "random seed (default: the scenario's)");
  app.add_option("--ticks", ticks, "ticks to run")->check(CLI::Range(1, 100000));
  return codiff::tools::RunBench(app, argc, argv, [&] {
    codiff::RetainLargeAllocations();  // as codiff's main and the Python module do
    codiff::sim::Scenario scenario = codiff::sim::LoadScenario(scenario_file);
    scenario.frames = ticks;
    codiff::pipeline::SimulatedFrames source(scenario, seed);
    double checksum = 0;
    int done = 0;
    const auto start = std::chrono::steady_clock::now();
    while (const auto frame = source.Next()) {
      for (const codiff::pipeline::AgentFrame& agent : frame->agents) {
        const codiff::lidar::PointCloud& c = agent.cloud;
        for (std::size_t i = 0; i < c.size(); ++i) {
          checksum += static_cast<double>(c.x[i]) + c.y[i] + c.z[i] + c.intensity[i];
        }
      }
      ++done;
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("ticks %d seconds %.6f checksum %.6e\n", done, seconds, checksum);
  });
}
