// codiff scan <scenario.yaml> --frame N --agent K [--sensor NAME] --out FILE.pcd [--png FILE.png]
// Runs the traffic to tick N and casts agent K's LiDAR sweep.
#include <cstdio>
#include <limits>
#include <memory>
#include <string>

#include "lidar/bev_image.h"
#include "lidar/lidar_world.h"
#include "lidar/pcd_io.h"
#include "lidar/sensor_model.h"
#include "sim/base/error.h"
#include "sim/base/progress.h"
#include "sim/scenario.h"
#include "sim/traffic.h"
#include "tools/commands.h"
#include "tools/flags.h"

namespace codiff::tools {

namespace {

struct ScanFlags {
  std::string scenario;
  int frame = 0;
  int agent = 0;
  std::string sensor;
  std::string out;
  std::string png;
  bool ascii = false;
  std::int64_t seed = -1;
};

void RunScan(const ScanFlags& flags) {
  sim::Scenario scenario = sim::LoadScenario(flags.scenario);
  if (flags.seed >= 0) scenario.random_seed = flags.seed;
  if (flags.frame >= scenario.frames) scenario.frames = flags.frame + 1;
  sim::Validate(scenario);
  sim::Traffic traffic(scenario);
  lidar::LidarWorld lidar(scenario, traffic.roads(), traffic.seed(), flags.sensor);

  ProgressBar progress("traffic", flags.frame + 1);
  const sim::WorldState* world = &traffic.Step();
  progress.Update(1);
  for (int i = 1; i <= flags.frame; ++i) {
    world = &traffic.Step();
    progress.Update(i + 1);
  }
  progress.Finish();
  const sim::Agent* agent = nullptr;
  for (const sim::Agent& a : world->agents) {
    if (a.id == flags.agent) agent = &a;
  }
  if (agent == nullptr) {
    std::string ids;
    for (const sim::Agent& a : world->agents)
      ids += (ids.empty() ? "" : ", ") + std::to_string(a.id);
    throw MakeError("--agent ", flags.agent, ": no such agent at tick ", flags.frame,
                    " (agents: ", ids, ")");
  }
  lidar.Update(*world);
  lidar::ScanStats stats;
  const lidar::PointCloud cloud = lidar.Scan(*world, *agent, &stats);
  lidar::PcdWriteOptions options;
  options.encoding = flags.ascii ? lidar::PcdEncoding::kAscii : lidar::PcdEncoding::kBinary;
  lidar::WritePcd(flags.out, cloud, options);
  if (!flags.png.empty()) lidar::WriteBevPng(flags.png, cloud, world->actors);
  std::printf("scenario %s  seed %lld  tick %d  agent %d (%s)  sensor %s %dx%d\n",
              scenario.name.c_str(), static_cast<long long>(traffic.seed()), flags.frame, agent->id,
              agent->kind == sim::AgentKind::kRsu ? "rsu" : "vehicle", cloud.sensor.c_str(),
              cloud.rings, cloud.columns);
  std::printf("points %zu  rays %lld  hit fraction %.3f  scan %.1f ms  world %lld triangles\n",
              cloud.size(), static_cast<long long>(stats.rays), stats.hit_fraction(),
              stats.milliseconds, static_cast<long long>(lidar.static_triangles()));
  std::printf("wrote %s%s%s\n", flags.out.c_str(), flags.png.empty() ? "" : " and ",
              flags.png.c_str());
}

}  // namespace

void AddScanCommand(CLI::App* app) {
  auto flags = std::make_shared<ScanFlags>();
  CLI::App* cmd = app->add_subcommand("scan", "Cast one agent's LiDAR sweep at one tick");
  cmd->add_option("scenario", flags->scenario, "scenario YAML file")->required();
  // --frame N runs N + 1 ticks, and a scenario runs at most 1 000 000 (its `frames`).
  cmd->add_option("--frame", flags->frame, "tick after the warm-up (0..999999)")
      ->check(IntInRange(0, 999999));
  cmd->add_option("--agent", flags->agent, "agent id (0 = ego, -1 = first RSU)");
  cmd->add_option("--sensor", flags->sensor, "sensor model for vehicles (overrides the scenario)")
      ->check(OneOf(lidar::SensorNames()));
  cmd->add_option("--out", flags->out, "output PCD file")->required();
  cmd->add_option("--png", flags->png, "bird's-eye PNG of the sweep");
  cmd->add_flag("--ascii", flags->ascii, "write ASCII PCD (default binary)");
  cmd->add_option("--seed", flags->seed, "random seed (default: the scenario's)")->check(Seed());
  cmd->callback([flags] { RunScan(*flags); });
}

}  // namespace codiff::tools
