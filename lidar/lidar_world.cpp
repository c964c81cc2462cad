#include "lidar/lidar_world.h"

#include <algorithm>

#include "lidar/scene.h"
#include "lidar/world_builder.h"
#include "sim/base/error.h"
#include "sim/sumo_inputs.h"

namespace codiff::lidar {

namespace {
SensorModel Sensor(const sim::Scenario& s, sim::SensorConfig config, const std::string& field,
                   const std::string& override_model) {
  if (!override_model.empty()) config.model = override_model;
  try {
    return MakeSensor(config, field);
  } catch (const Error& e) {
    throw MakeError(s.source_file, ": ", e.what());
  }
}
}  // namespace

LidarWorld::~LidarWorld() = default;

std::int64_t LidarWorld::static_triangles() const {
  return static_cast<std::int64_t>(scene_->static_triangles());
}

LidarWorld::LidarWorld(const sim::Scenario& scenario, const sim::RoadGeometry& roads,
                       std::int64_t seed, const std::string& vehicle_sensor_override)
    : seed_(seed) {
  const SensorModel vehicle =
      Sensor(scenario, scenario.lidar.vehicle, "lidar.vehicle", vehicle_sensor_override);
  const SensorModel rsu = Sensor(scenario, scenario.lidar.rsu, "lidar.rsu", "");
  vehicle_ = std::make_unique<Scanner>(vehicle, scenario.lidar.physics);
  rsu_ = std::make_unique<Scanner>(rsu, scenario.lidar.physics);
  sweep_ = std::max(vehicle.sweep_duration(), rsu.sweep_duration());
  const auto world_seed = static_cast<std::uint64_t>(sim::DeriveSeed(seed, "lidar-world"));
  scene_ = std::make_unique<Scene>(BuildStaticWorld(roads, scenario.lidar.world, world_seed),
                                   scenario.lidar.physics.motion_distortion);
}

void LidarWorld::Update(const sim::WorldState& world) { scene_->Update(world, sweep_); }

ScanRequest LidarWorld::RequestFor(const sim::WorldState& world, const sim::Agent& agent) const {
  ScanRequest request;
  request.pose = agent.lidar;
  request.stamp = world.time;
  if (agent.kind == sim::AgentKind::kVehicle) {
    if (const sim::Actor* carrier = world.FindActor(agent.actor_id)) {
      request.velocity = carrier->velocity;
      request.hide_uid = carrier->uid;
    }
  }
  // A stream per (run, tick, agent): reproducible, and different every sweep.
  request.seed = static_cast<std::uint64_t>(sim::DeriveSeed(
      seed_, "scan/" + std::to_string(world.tick) + "/" + std::to_string(agent.id)));
  return request;
}

PointCloud LidarWorld::Scan(const sim::WorldState& world, const sim::Agent& agent,
                            ScanStats* stats) {
  return scanner(agent.kind).Scan(scene_.get(), RequestFor(world, agent), stats);
}

}  // namespace codiff::lidar
