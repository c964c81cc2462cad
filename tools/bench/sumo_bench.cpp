// SUMO step time vs vehicle count, and ticks/s of the traffic world on each shipped scenario.
//
//   build/bench/sumo_bench [--quick]
//
// Part 1 runs a 10 × 10 grid of 150 m blocks at three demand levels (about 100, 500 and 2000
// vehicles at steady state) and times, in the same run and on the same simulation, the bare
// libsumo step against codiff's full tick (step + subscription read-out + actor conversion +
// agent update). Part 2 times `codiff traffic`'s loop (tick + JSON line) on each shipped scenario.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "sim/base/files.h"
#include "sim/scenario.h"
#include "sim/sumo_inputs.h"
#include "sim/sumo_session.h"
#include "sim/traffic.h"
#include "sim/world_state_json.h"

namespace {

using Clock = std::chrono::steady_clock;
using codiff::sim::Scenario;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

Scenario GridScenario(double period, double warmup) {
  const std::string yaml =
      "name: bench_grid\nrandom_seed: 1\nnetwork:\n  kind: grid\n"
      "  grid: {x_number: 10, y_number: 10, x_length: 150, y_length: 150}\n"
      "demand: {period: " +
      std::to_string(period) + ", min_distance: 600, warmup: " + std::to_string(warmup) +
      "}\nagents: {connected_vehicles: 5}\n";
  return codiff::sim::ParseScenario(yaml, "<bench>", "");
}

struct Row {
  double period = 0;
  double vehicles = 0;
  double bare_ms = 0;
  double full_ms = 0;
};

Row MeasureGrid(double period, int steps, double warmup) {
  const Scenario scenario = GridScenario(period, warmup);
  Row row;
  row.period = period;
  {
    // Bare: libsumo steps only, same inputs and seed.
    const auto inputs =
        codiff::sim::PrepareSumoInputs(scenario, scenario.random_seed, codiff::DefaultCacheDir());
    auto session = codiff::sim::StartLibsumo(
        codiff::sim::SumoArguments(scenario, inputs, scenario.random_seed));
    const long warmup_steps = static_cast<long>(warmup / scenario.sumo.step);
    for (long i = 0; i < warmup_steps; ++i) session->Step();
    const auto start = Clock::now();
    for (int i = 0; i < steps; ++i) session->Step();
    row.bare_ms = 1e3 * Seconds(start) / steps;
  }
  {
    codiff::sim::Traffic traffic(scenario);
    std::vector<double> counts;
    counts.reserve(static_cast<std::size_t>(steps));
    const auto start = Clock::now();
    for (int i = 0; i < steps; ++i) counts.push_back(traffic.Step().actors.size());
    row.full_ms = 1e3 * Seconds(start) / steps;
    std::sort(counts.begin(), counts.end());
    row.vehicles = counts[counts.size() / 2];
  }
  return row;
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  const int steps = quick ? 50 : 300;
  const double warmup = quick ? 120 : 400;
  try {
    std::printf(
        "SUMO step time vs vehicle count (10x10 grid, 150 m blocks, %d steps after %.0f s "
        "warm-up)\n",
        steps, warmup);
    std::printf("%8s %10s %14s %14s %10s\n", "period", "vehicles", "bare step ms", "full tick ms",
                "full/bare");
    for (const double period : {2.0, 0.4, 0.1}) {
      const Row r = MeasureGrid(period, steps, warmup);
      std::printf("%8.2f %10.0f %14.3f %14.3f %10.2f\n", r.period, r.vehicles, r.bare_ms, r.full_ms,
                  r.full_ms / r.bare_ms);
    }
    std::printf(
        "\ncodiff traffic loop (tick + JSON line), %d ticks after each scenario's warm-up\n",
        steps);
    std::printf("%14s %10s %10s %12s %14s\n", "scenario", "vehicles", "ms/tick", "ticks/s",
                "x real time");
    for (const char* name : {"intersection", "urban_grid", "highway", "dense_jam"}) {
      const Scenario scenario = codiff::sim::LoadScenario(std::string(CODIFF_SOURCE_DIR) +
                                                          "/scenarios/" + name + ".yaml");
      codiff::sim::Traffic traffic(scenario);
      std::size_t bytes = 0;
      double vehicles = 0;
      const auto start = Clock::now();
      for (int i = 0; i < steps; ++i) {
        const auto& world = traffic.Step();
        bytes += codiff::sim::ToJsonLine(world).size();
        vehicles += world.actors.size();
      }
      const double seconds = Seconds(start);
      std::printf("%14s %10.0f %10.3f %12.1f %14.1f\n", name, vehicles / steps,
                  1e3 * seconds / steps, steps / seconds, steps * scenario.sumo.step / seconds);
      (void)bytes;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sumo_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
