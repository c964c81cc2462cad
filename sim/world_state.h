#pragma once
// What the traffic world looks like at one tick, in the world frame W of the SUMO network:
// x east, y north, z up, right-handed, metres, radians. Every later stage reads this struct.

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

namespace codiff::sim {

enum class ActorClass : std::uint8_t { kCar, kVan, kTruck, kBus, kMotorcycle, kBicycle };

/// "car", "van", ... (the names used in scenario files and JSON).
const char* ActorClassName(ActorClass c);
/// Parses a name from ActorClassName(); returns false for anything else.
bool ParseActorClass(const std::string& name, ActorClass* out);
/// Maps a SUMO vClass ("passenger", "delivery", "truck", ...) to an actor class; false if unknown.
bool ActorClassFromSumoVClass(const std::string& vclass, ActorClass* out);

/// A pose on the (flat) ground plane plus height: X_W_B with roll = pitch = 0.
struct PlanarPose {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< m, in W
  double yaw = 0.0;  ///< rad, counter-clockwise from W's x axis (east), in (-pi, pi]

  Eigen::Isometry3d ToIsometry() const;
};

/// A traffic participant as a 3D box.
struct Actor {
  std::string id;  ///< SUMO vehicle id: stable for the actor's life
  int uid = 0;     ///< numeric id, unique in the run (first seen = 0, 1, ...): point labels, OPV2V
  ActorClass cls = ActorClass::kCar;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();    ///< box centre in W (z = ground + h/2)
  Eigen::Vector3d size = Eigen::Vector3d::Zero();      ///< length, width, height (m)
  double yaw = 0.0;                                    ///< rad, heading of the box's x axis
  double speed = 0.0;                                  ///< m/s along the heading
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();  ///< m/s in W
};

enum class AgentKind : std::uint8_t { kVehicle, kRsu };

/// A connected agent: a vehicle with a LiDAR on its roof or a roadside unit on a mast.
struct Agent {
  int id = 0;  ///< slot: 0 is the ego; vehicles 0..K-1, RSUs -1, -2, ... (V2XSet convention)
  AgentKind kind = AgentKind::kVehicle;
  std::string actor_id;  ///< the vehicle carrying it (empty for RSUs)
  PlanarPose lidar;      ///< true LiDAR pose X_W_L (L: x forward, y left, z up)
};

struct WorldState {
  double time = 0.0;          ///< s of simulation time (warm-up included)
  std::int64_t tick = 0;      ///< recorded tick index, 0 at the end of the warm-up
  std::vector<Actor> actors;  ///< sorted by id
  std::vector<Agent> agents;  ///< vehicles by slot, then RSUs

  /// The actor with this id, or nullptr.
  const Actor* FindActor(const std::string& id) const;
};

}  // namespace codiff::sim
