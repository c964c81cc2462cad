// The LiDAR simulator's speed, as ratios measured in one run on one scene.
//
//   build/bench/lidar_bench [--ticks N] [--help]
//
// Scene: scenarios/urban_grid.yaml after its warm-up, with 5 connected vehicles carrying HDL-64
// sensors (64 x 2048 rays per sweep). Reports
//   1. the full sensor model (Scanner::Scan: rays, physics, noise, drop-off, labels, compaction)
//      against the bare Embree kernel on exactly the same rays (rtcIntersect1 + hit count):
//      rays/s of each and their ratio;
//   2. points/s of the full model on 1 and 2 threads, and the scaling;
//   3. the real-time factor of 5 agents at 10 Hz: simulated seconds per wall-clock second, for the
//      LiDAR alone (instance update + 5 sweeps) and with the SUMO step included.
#include <tbb/global_control.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <string>

#include "lidar/lidar_world.h"
#include "lidar/scene.h"
#include "sim/traffic.h"
#include "tools/flags.h"

namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Sweeps timed per measurement, after one to warm caches and threads.
constexpr int kRepeats = 30;

// One sensor's sweep of one scene, as the measurements repeat it.
struct Sweep {
  codiff::lidar::LidarWorld& sensors;
  codiff::lidar::Scanner& scanner;
  const codiff::lidar::ScanRequest& request;
  double rays_per_sweep;
};

// Rays per second of `sweep_once`, run kRepeats times after a warm-up.
template <typename SweepOnce>
double RaysPerSecond(const Sweep& sweep, SweepOnce&& sweep_once) {
  sweep_once();  // warm caches and threads
  const auto start = Clock::now();
  for (int i = 0; i < kRepeats; ++i) sweep_once();
  return kRepeats * sweep.rays_per_sweep / Since(start);
}

// The bare kernel against the full model at each packet width; sets the scanner to the fastest
// width and returns the points of the full model's last sweep.
std::size_t ComparePacketWidths(const Sweep& sweep) {
  codiff::lidar::Scanner& scanner = sweep.scanner;
  std::size_t points = 0;
  std::printf("\n%-12s %16s %16s %18s\n", "2 threads", "bare Mrays/s", "full Mrays/s",
              "full / bare");
  int best_width = 1;
  double best_full = 0;
  for (const int width : {1, 4, 8, 16}) {
    scanner.set_packet_width(width);
    const double bare =
        RaysPerSecond(sweep, [&] { scanner.IntersectOnly(&sweep.sensors.scene(), sweep.request); });
    const double full = RaysPerSecond(
        sweep, [&] { points = scanner.Scan(&sweep.sensors.scene(), sweep.request).size(); });
    const std::string name = width == 1 ? "rtcIntersect1" : "rtcIntersect" + std::to_string(width);
    std::printf("%-16s %12.2f %16.2f %18.3f\n", name.c_str(), bare / 1e6, full / 1e6, full / bare);
    if (full > best_full) {
      best_full = full;
      best_width = width;
    }
  }
  scanner.set_packet_width(best_width);
  std::printf("(the rest uses packet width %d)\n", best_width);
  return points;
}

// The full model's rays and points per second on 1 and 2 threads, and the scaling.
void CompareThreads(const Sweep& sweep, std::size_t points) {
  std::printf("\n%-34s %12s %12s %12s\n", "full model", "Mrays/s", "Mpoints/s", "scaling");
  const double points_per_ray = points / sweep.rays_per_sweep;
  double one = 0;
  for (const int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    const double r =
        RaysPerSecond(sweep, [&] { sweep.scanner.Scan(&sweep.sensors.scene(), sweep.request); });
    if (threads == 1) one = r;
    std::printf("%-34s %12.2f %12.2f %12.2f\n", (std::to_string(threads) + " thread(s)").c_str(),
                r / 1e6, r * points_per_ray / 1e6, r / one);
  }
}

// The real-time factor of every agent's sweep at 10 Hz over `ticks`, LiDAR alone and with the
// SUMO step.
void MeasureRealTime(codiff::sim::Traffic& traffic, codiff::lidar::LidarWorld& sensors,
                     double step_seconds, int ticks) {
  double lidar_seconds = 0;
  const auto start = Clock::now();
  std::size_t total_points = 0;
  for (int t = 0; t < ticks; ++t) {
    const codiff::sim::WorldState& world = traffic.Step();
    const auto lidar_start = Clock::now();
    sensors.Update(world);
    for (const codiff::sim::Agent& agent : world.agents)
      total_points += sensors.Scan(world, agent).size();
    lidar_seconds += Since(lidar_start);
  }
  const double all_seconds = Since(start);
  const double simulated = ticks * step_seconds;
  std::printf("\n5 agents x HDL-64 at 10 Hz over %d ticks (%.0f points per sweep)\n", ticks,
              total_points / (5.0 * ticks));
  std::printf("%-34s %12.1f ms/tick %8.2f x real time\n", "LiDAR (update + 5 sweeps)",
              1e3 * lidar_seconds / ticks, simulated / lidar_seconds);
  std::printf("%-34s %12.1f ms/tick %8.2f x real time\n", "with the SUMO step",
              1e3 * all_seconds / ticks, simulated / all_seconds);
}

}  // namespace

int main(int argc, char** argv) {
  int ticks = 20;
  CLI::App app(
      "The LiDAR simulator's speed on urban_grid with 5 HDL-64 vehicles: the full sensor model "
      "against the bare Embree kernel, its scaling on 1 and 2 threads, and the real-time factor "
      "of 5 agents at 10 Hz.",
      "lidar_bench");
  app.add_option("--ticks", ticks, "ticks of the real-time measurement (default 20)")
      ->check(codiff::tools::IntAtLeast(1));
  CLI11_PARSE(app, argc, argv);
  try {
    namespace sim = codiff::sim;
    namespace lidar = codiff::lidar;
    sim::Scenario scenario =
        sim::LoadScenario(std::string(CODIFF_SOURCE_DIR) + "/scenarios/urban_grid.yaml");
    scenario.agents.connected_vehicles = 5;
    scenario.lidar.vehicle.model = "hdl64";
    sim::Traffic traffic(scenario);
    lidar::LidarWorld sensors(scenario, traffic.roads(), traffic.seed());
    const sim::WorldState& first = traffic.Step();
    // Run the benchmark with the kernel width that measures fastest below.
    sensors.Update(first);
    const sim::Agent& ego = first.agents.front();
    lidar::Scanner& scanner = sensors.scanner(sim::AgentKind::kVehicle);
    const lidar::ScanRequest request = sensors.RequestFor(first, ego);
    const double rays_per_sweep =
        static_cast<double>(scanner.sensor().rings()) * scanner.sensor().columns;
    std::printf("scene: urban_grid, %zu actors, %zu static triangles; sensor %s %dx%d\n",
                first.actors.size(), sensors.scene().static_triangles(),
                scanner.sensor().name.c_str(), scanner.sensor().rings(), scanner.sensor().columns);
    const Sweep sweep{sensors, scanner, request, rays_per_sweep};
    const std::size_t points = ComparePacketWidths(sweep);
    CompareThreads(sweep, points);
    MeasureRealTime(traffic, sensors, scenario.sumo.step, ticks);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lidar_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
