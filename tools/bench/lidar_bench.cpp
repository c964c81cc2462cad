// The LiDAR simulator's speed, as ratios measured in one run on one scene.
//
//   build/bench/lidar_bench [--ticks N]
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

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "lidar/lidar_world.h"
#include "lidar/scene.h"
#include "sim/traffic.h"

namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

}  // namespace

int main(int argc, char** argv) {
  int ticks = 20;
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], "--ticks") == 0) ticks = std::atoi(argv[i + 1]);
  }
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

    auto rate = [&](auto&& sweep, int repeats) {
      sweep();  // warm caches and threads
      const auto start = Clock::now();
      for (int i = 0; i < repeats; ++i) sweep();
      return repeats * rays_per_sweep / Since(start);
    };
    const int repeats = 30;
    std::size_t points = 0;
    std::printf("\n%-12s %16s %16s %18s\n", "2 threads", "bare Mrays/s", "full Mrays/s",
                "full / bare");
    int best_width = 1;
    double best_full = 0;
    for (const int width : {1, 4, 8, 16}) {
      scanner.set_packet_width(width);
      const double bare = rate([&] { scanner.IntersectOnly(&sensors.scene(), request); }, repeats);
      const double full =
          rate([&] { points = scanner.Scan(&sensors.scene(), request).size(); }, repeats);
      const std::string name =
          width == 1 ? "rtcIntersect1" : "rtcIntersect" + std::to_string(width);
      std::printf("%-16s %12.2f %16.2f %18.3f\n", name.c_str(), bare / 1e6, full / 1e6,
                  full / bare);
      if (full > best_full) {
        best_full = full;
        best_width = width;
      }
    }
    scanner.set_packet_width(best_width);
    std::printf("(the rest uses packet width %d)\n", best_width);

    std::printf("\n%-34s %12s %12s %12s\n", "full model", "Mrays/s", "Mpoints/s", "scaling");
    const double points_per_ray = points / rays_per_sweep;
    double one = 0;
    for (const int threads : {1, 2}) {
      tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
      const double r = rate([&] { scanner.Scan(&sensors.scene(), request); }, repeats);
      if (threads == 1) one = r;
      std::printf("%-34s %12.2f %12.2f %12.2f\n", (std::to_string(threads) + " thread(s)").c_str(),
                  r / 1e6, r * points_per_ray / 1e6, r / one);
    }

    double lidar_seconds = 0;
    const auto start = Clock::now();
    std::size_t total_points = 0;
    for (int t = 0; t < ticks; ++t) {
      const sim::WorldState& world = traffic.Step();
      const auto lidar_start = Clock::now();
      sensors.Update(world);
      for (const sim::Agent& agent : world.agents)
        total_points += sensors.Scan(world, agent).size();
      lidar_seconds += Since(lidar_start);
    }
    const double all_seconds = Since(start);
    const double simulated = ticks * scenario.sumo.step;
    std::printf("\n5 agents x HDL-64 at 10 Hz over %d ticks (%.0f points per sweep)\n", ticks,
                total_points / (5.0 * ticks));
    std::printf("%-34s %12.1f ms/tick %8.2f x real time\n", "LiDAR (update + 5 sweeps)",
                1e3 * lidar_seconds / ticks, simulated / lidar_seconds);
    std::printf("%-34s %12.1f ms/tick %8.2f x real time\n", "with the SUMO step",
                1e3 * all_seconds / ticks, simulated / all_seconds);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lidar_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
