#pragma once
// The LiDAR side of a scenario: its static world, the moving actors and one scanner per agent
// kind, kept in step with the traffic world. One tick:
//
//   LidarWorld lidar(scenario, traffic.roads(), seed);
//   lidar.Update(world);                                  // move the actor instances
//   PointCloud cloud = lidar.Scan(world, world.agents[k]);  // one agent's sweep

#include <cstdint>
#include <memory>

#include "lidar/scanner.h"
#include "sim/road_geometry.h"
#include "sim/scenario.h"
#include "sim/world_state.h"

namespace codiff::lidar {

class LidarWorld {
 public:
  /// Builds the static world from the roads and the scenario's lidar.world settings.
  /// @throws codiff::Error on a bad sensor config (naming lidar.vehicle / lidar.rsu) or an empty
  ///         world.
  LidarWorld(const sim::Scenario& scenario, const sim::RoadGeometry& roads, std::int64_t seed,
             const std::string& vehicle_sensor_override = "");
  ~LidarWorld();
  LidarWorld(const LidarWorld&) = delete;
  LidarWorld& operator=(const LidarWorld&) = delete;

  /// Moves the actors to this tick's poses (and, with motion distortion, their motion over the
  /// sweep).
  void Update(const sim::WorldState& world);

  /// One agent's sweep starting at world.time. Vehicles never see their own body.
  PointCloud Scan(const sim::WorldState& world, const sim::Agent& agent,
                  ScanStats* stats = nullptr);

  Scanner& scanner(sim::AgentKind kind) { return kind == sim::AgentKind::kRsu ? *rsu_ : *vehicle_; }
  /// The Embree scene (lidar/scene.h, which only lidar/, its tests and benchmarks include).
  Scene& scene() { return *scene_; }
  /// Triangles of the static world.
  std::int64_t static_triangles() const;

  /// The request Scan() would make for this agent (pose, velocity, hidden actor, seed).
  ScanRequest RequestFor(const sim::WorldState& world, const sim::Agent& agent) const;

 private:
  std::int64_t seed_;
  std::unique_ptr<Scene> scene_;
  std::unique_ptr<Scanner> vehicle_;
  std::unique_ptr<Scanner> rsu_;
  double sweep_ = 0.1;
};

}  // namespace codiff::lidar
