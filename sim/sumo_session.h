#pragma once
// A running SUMO simulation, behind one interface for both of SUMO's C++ APIs:
//   libsumo  — SUMO inside this process (the default, fastest);
//   libtraci — the same calls over TraCI to a `sumo --remote-port` server.
// Only sim/ sees SUMO's headers; every SUMO error leaves here as a codiff::Error with context.
// SUMO allows one simulation per process per API: close one session before starting the next.

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "sim/road_geometry.h"

namespace codiff::sim {

/// What SUMO reports for one vehicle at one step (SUMO's conventions: see sumo_convert.h).
struct SumoVehicleSample {
  std::string id;
  Eigen::Vector3d front_bumper = Eigen::Vector3d::Zero();  ///< front-bumper centre, z = ground
  double compass_degrees = 0.0;                            ///< 0 = north, clockwise
  double speed = 0.0;                                      ///< m/s
};

/// What does not change during a vehicle's life.
struct SumoVehicleInfo {
  std::string vclass;
  double length = 0.0;
  double width = 0.0;
  double height = 0.0;
};

/// A vehicle a scene puts on the road itself (sim/typology.h), not drawn by randomTrips.
struct ScriptedVehicle {
  std::string id;
  std::vector<std::string> edges;                  ///< its route
  std::string vclass = "passenger";                ///< passenger | truck (SUMO vClass)
  double length = 4.5, width = 1.8, height = 1.5;  ///< m
  int lane = 0;                                    ///< index on the first edge, 0 = rightmost
  double position = 0.0;   ///< m along the first edge's lane, of the front bumper
  double speed = 0.0;      ///< m/s at insertion
  double max_speed = 0.0;  ///< m/s the vehicle may reach (0: its class's)
};

/// One collision SUMO detected in the last step (--collision.action warn reports a pair again
/// each step they stay in contact).
struct SumoCollision {
  std::string collider, victim;
  std::string type;  ///< "collision" (on a lane) | "junction"
  std::string lane;  ///< where
};

/// SUMO's speed modes (TraCI's bit field, SUMO 1.15): which of its own checks a controlled
/// vehicle's commanded speed still passes through. kPhysical keeps the acceleration and
/// deceleration bounds and drops the safe gap, the right of way and the speed limit, so that a
/// perception miss can end in a collision; kIgnoreRightOfWay keeps car following and red lights
/// but not priority (a foe that does not yield); kDefault is SUMO's own.
enum class SpeedMode { kDefault = 31, kPhysical = 6, kIgnoreRightOfWay = 23 };

class SumoSession {
 public:
  virtual ~SumoSession() = default;

  /// Advances one step. @throws codiff::Error if SUMO fails.
  virtual void Step() = 0;
  virtual double Time() = 0;
  /// Every vehicle on the road now (not those SUMO is teleporting out of a jam), sorted by id.
  virtual std::vector<SumoVehicleSample> Vehicles() = 0;
  /// Static data of a vehicle seen in Vehicles().
  virtual const SumoVehicleInfo& Info(const std::string& vehicle_id) = 0;
  /// Centre of a junction in the network frame (z = ground). @throws codiff::Error if there is no
  /// such junction.
  virtual Eigen::Vector3d JunctionPosition(const std::string& junction_id) = 0;
  /// The network's lanes, junctions and polygons (read once; it does not change).
  virtual RoadGeometry Roads() = 0;
  /// Vehicles still to be inserted (loaded but not yet departed).
  virtual int PendingVehicles() = 0;

  // Control, for the closed loop (codiff drive). Each @throws codiff::Error naming the vehicle.

  /// Inserts `vehicle` now (SUMO places it at the next step; no autonomous lane changes).
  virtual void AddVehicle(const ScriptedVehicle& vehicle) = 0;
  /// The speed `id` drives at from the next step on, as far as its speed mode lets it; < 0 hands
  /// the speed back to SUMO's driver model.
  virtual void SetSpeed(const std::string& id, double speed) = 0;
  virtual void SetSpeedMode(const std::string& id, SpeedMode mode) = 0;
  /// The deceleration bound of kPhysical, m/s² (SUMO's "decel" of the vehicle).
  virtual void SetDeceleration(const std::string& id, double deceleration) = 0;
  /// Its emergency deceleration (SUMO's "emergencyDecel"), m/s².
  virtual double EmergencyDeceleration(const std::string& id) = 0;
  /// Moves `id` to lane `lane` of its edge over SUMO's lane-change duration, and keeps it there
  /// for `hold_s`.
  virtual void ChangeLane(const std::string& id, int lane, double hold_s) = 0;
  /// Collisions SUMO detected in the last step.
  virtual std::vector<SumoCollision> Collisions() = 0;
  /// The centre line of what is left of `id`'s route, from the start of its current lane: its
  /// lanes and the lanes inside the junctions between them, in the network frame. Empty for a
  /// vehicle not on the road.
  virtual std::vector<Eigen::Vector2d> RouteAhead(const std::string& id) = 0;
  /// Metres `id` has driven along its current lane.
  virtual double LanePosition(const std::string& id) = 0;
  /// Ids of vehicles that arrived (left the network) in the last step.
  virtual std::vector<std::string> Arrived() = 0;
};

/// Starts SUMO in-process with `arguments` (sumo's command line without the binary).
/// @throws codiff::Error carrying SUMO's message if it does not start (e.g. an unloadable network).
std::unique_ptr<SumoSession> StartLibsumo(const std::vector<std::string>& arguments);

/// Connects over TraCI to a sumo server at host:port (retrying for about 10 s), or — when port is
/// 0 — starts `sumo` with `arguments` on a free port and connects to it. Ignores SIGPIPE from then
/// on (libtraci's sends would otherwise kill the process when the server is gone) and keeps
/// libtraci's retry messages off stdout. A server at host:port is reached through a TraciRelay:
/// an answer that is not TraCI, or none within `answer_timeout_s`, fails the call that waits for
/// it with a codiff::Error saying so, instead of aborting or hanging.
/// @throws codiff::Error if no connection can be made: "cannot connect to SUMO at host:port
///         (sumo.host, sumo.port): <reason> ...".
std::unique_ptr<SumoSession> ConnectTraci(const std::string& host, int port,
                                          const std::vector<std::string>& arguments,
                                          double answer_timeout_s);

}  // namespace codiff::sim
