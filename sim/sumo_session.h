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
