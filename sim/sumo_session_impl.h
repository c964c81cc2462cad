#pragma once
// The SumoSession implementation shared by libsumo and libtraci. Include only after exactly one of
// <libsumo/libsumo.h> or <libsumo/libtraci.h>, in that API's own translation unit: both headers
// declare their classes in LIBSUMO_NAMESPACE (libsumo or libtraci).
//
// Vehicles are read through per-vehicle subscriptions (position, angle, speed): one round trip per
// step instead of three per vehicle, which is what makes the TraCI backend usable at 1000 vehicles.

#include <algorithm>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "sim/base/error.h"
#include "sim/sumo_session.h"

// An unnamed namespace on purpose: each backend's translation unit compiles its own SessionImpl
// against its own API, and the two must not be merged by the linker as one inline class.
namespace codiff::sim {
namespace {

namespace api = LIBSUMO_NAMESPACE;

/// A number as SUMO's string arguments take it, without loss.
inline std::string Num(double x) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.17g", x);
  return text;
}

/// Runs a SUMO call and turns whatever SUMO throws into a codiff::Error.
template <typename F>
auto Guard(const char* backend, const std::string& what, F&& call) -> decltype(call()) {
  try {
    return call();
  } catch (const libsumo::TraCIException& e) {
    throw MakeError(backend, ": ", what, ": ", e.what());
  } catch (const codiff::Error&) {
    throw;
  } catch (const std::exception& e) {
    throw MakeError(backend, ": ", what, ": ", e.what());
  }
}

class SessionImpl final : public SumoSession {
 public:
  /// `connection_failure` (TraCI) says why the connection to the server was cut, or "";
  /// `on_close` runs once the simulation is closed.
  explicit SessionImpl(const char* backend,
                       std::function<std::string()> connection_failure = nullptr,
                       std::function<void()> on_close = nullptr)
      : backend_(backend),
        connection_failure_(std::move(connection_failure)),
        on_close_(std::move(on_close)) {}
  SessionImpl(const SessionImpl&) = delete;
  SessionImpl& operator=(const SessionImpl&) = delete;
  SessionImpl(SessionImpl&&) = delete;
  SessionImpl& operator=(SessionImpl&&) = delete;
  ~SessionImpl() override {
    try {
      api::Simulation::close();
    } catch (...) {
      // Closing a session that SUMO already ended is not an error worth reporting.
    }
    if (on_close_) on_close_();
  }

  void Step() override {
    Call("simulation step", [&] {
      api::Simulation::step();
      for (const std::string& id : api::Simulation::getDepartedIDList()) {
        api::Vehicle::subscribe(id,
                                {libsumo::VAR_POSITION3D, libsumo::VAR_ANGLE, libsumo::VAR_SPEED});
      }
      for (const std::string& id : api::Simulation::getArrivedIDList()) info_.erase(id);
    });
  }

  double Time() override {
    return Call("simulation time", [] { return api::Simulation::getTime(); });
  }

  std::vector<SumoVehicleSample> Vehicles() override {
    const libsumo::SubscriptionResults results =
        Call("vehicle subscriptions", [] { return api::Vehicle::getAllSubscriptionResults(); });
    std::vector<SumoVehicleSample> samples;
    samples.reserve(results.size());
    for (const auto& [id, values] : results) {  // a std::map: sorted by id
      SumoVehicleSample sample;
      sample.id = id;
      const auto position = Value<libsumo::TraCIPosition>(values, libsumo::VAR_POSITION3D, id);
      sample.front_bumper = {position.x, position.y, position.z};
      sample.compass_degrees = Value<libsumo::TraCIDouble>(values, libsumo::VAR_ANGLE, id).value;
      sample.speed = Value<libsumo::TraCIDouble>(values, libsumo::VAR_SPEED, id).value;
      // A vehicle being teleported out of a jam is off the road: SUMO reports invalid values.
      if (position.x == libsumo::INVALID_DOUBLE_VALUE || sample.speed < 0) continue;
      samples.push_back(std::move(sample));
    }
    return samples;
  }

  const SumoVehicleInfo& Info(const std::string& vehicle_id) override {
    auto it = info_.find(vehicle_id);
    if (it != info_.end()) return it->second;
    SumoVehicleInfo info = Call("vehicle '" + vehicle_id + "'", [&] {
      SumoVehicleInfo out;
      out.vclass = api::Vehicle::getVehicleClass(vehicle_id);
      out.length = api::Vehicle::getLength(vehicle_id);
      out.width = api::Vehicle::getWidth(vehicle_id);
      out.height = api::Vehicle::getHeight(vehicle_id);
      return out;
    });
    return info_.emplace(vehicle_id, std::move(info)).first->second;
  }

  Eigen::Vector3d JunctionPosition(const std::string& junction_id) override {
    return Call("junction '" + junction_id + "'", [&] {
      const libsumo::TraCIPosition p = api::Junction::getPosition(junction_id, /*includeZ=*/true);
      return Eigen::Vector3d(p.x, p.y, p.z == libsumo::INVALID_DOUBLE_VALUE ? 0.0 : p.z);
    });
  }

  RoadGeometry Roads() override {
    return Call("reading the road network", [] {
      auto points = [](const libsumo::TraCIPositionVector& shape) {
        std::vector<Eigen::Vector2d> out;
        for (const libsumo::TraCIPosition& p : shape.value) out.emplace_back(p.x, p.y);
        return out;
      };
      RoadGeometry roads;
      for (const std::string& id : api::Lane::getIDList()) {
        if (!id.empty() && id[0] == ':') continue;  // inside a junction
        LaneGeometry lane;
        lane.id = id;
        lane.centerline = points(api::Lane::getShape(id));
        lane.width = api::Lane::getWidth(id);
        const std::vector<std::string> allowed = api::Lane::getAllowed(id);
        lane.sidewalk = allowed.size() == 1 && allowed[0] == "pedestrian";
        if (lane.centerline.size() >= 2) roads.lanes.push_back(std::move(lane));
      }
      for (const std::string& id : api::Junction::getIDList()) {
        if (!id.empty() && id[0] == ':') continue;
        JunctionGeometry junction;
        junction.id = id;
        const libsumo::TraCIPosition c = api::Junction::getPosition(id);
        junction.center = {c.x, c.y};
        junction.outline = points(api::Junction::getShape(id));
        roads.junctions.push_back(std::move(junction));
      }
      for (const std::string& id : api::Polygon::getIDList()) {
        roads.polygons.push_back(
            {id, api::Polygon::getType(id), points(api::Polygon::getShape(id))});
      }
      auto by_id = [](const auto& a, const auto& b) { return a.id < b.id; };
      std::sort(roads.lanes.begin(), roads.lanes.end(), by_id);
      std::sort(roads.junctions.begin(), roads.junctions.end(), by_id);
      std::sort(roads.polygons.begin(), roads.polygons.end(), by_id);
      bool first = true;
      auto grow = [&](const Eigen::Vector2d& p) {
        roads.min = first ? p : roads.min.cwiseMin(p);
        roads.max = first ? p : roads.max.cwiseMax(p);
        first = false;
      };
      for (const LaneGeometry& lane : roads.lanes) {
        for (const auto& p : lane.centerline) grow(p);
      }
      for (const JunctionGeometry& junction : roads.junctions) {
        grow(junction.center);
        for (const auto& p : junction.outline) grow(p);
      }
      return roads;
    });
  }

  int PendingVehicles() override {
    return Call("pending vehicles", [] { return api::Simulation::getMinExpectedNumber(); });
  }

  void AddVehicle(const ScriptedVehicle& v) override {
    Call("adding vehicle '" + v.id + "'", [&] {
      const std::string type = "scripted_" + v.id;
      api::VehicleType::copy("DEFAULT_VEHTYPE", type);
      api::VehicleType::setVehicleClass(type, v.vclass);
      api::VehicleType::setLength(type, v.length);
      api::VehicleType::setWidth(type, v.width);
      api::VehicleType::setHeight(type, v.height);
      if (v.max_speed > 0) api::VehicleType::setMaxSpeed(type, v.max_speed);
      // A short reaction time lets SUMO insert a scene's close following (0.6 s headways); the
      // scene's vehicles are driven blind or by the planner, not by SUMO's car following.
      api::VehicleType::setTau(type, 0.2);
      api::Route::add("route_" + v.id, v.edges);
      api::Vehicle::add(v.id, "route_" + v.id, type, "now", std::to_string(v.lane), Num(v.position),
                        Num(v.speed));
      api::Vehicle::setLaneChangeMode(v.id, 0);  // scenes change lanes by ChangeLane only
    });
  }

  void SetSpeed(const std::string& id, double speed) override {
    Call("vehicle '" + id + "': setting its speed", [&] { api::Vehicle::setSpeed(id, speed); });
  }

  void SetSpeedMode(const std::string& id, SpeedMode mode) override {
    Call("vehicle '" + id + "': setting its speed mode",
         [&] { api::Vehicle::setSpeedMode(id, static_cast<int>(mode)); });
  }

  void SetDeceleration(const std::string& id, double deceleration) override {
    Call("vehicle '" + id + "': setting its deceleration",
         [&] { api::Vehicle::setDecel(id, deceleration); });
  }

  double EmergencyDeceleration(const std::string& id) override {
    return Call("vehicle '" + id + "': emergency deceleration",
                [&] { return api::Vehicle::getEmergencyDecel(id); });
  }

  void ChangeLane(const std::string& id, int lane, double hold_s) override {
    Call("vehicle '" + id + "': changing lane",
         [&] { api::Vehicle::changeLane(id, lane, hold_s); });
  }

  std::vector<SumoCollision> Collisions() override {
    return Call("collisions", [] {
      std::vector<SumoCollision> out;
      for (const libsumo::TraCICollision& c : api::Simulation::getCollisions()) {
        out.push_back({c.collider, c.victim, c.type, c.lane});
      }
      return out;
    });
  }

  std::vector<Eigen::Vector2d> RouteAhead(const std::string& id) override {
    return Call("vehicle '" + id + "': its route ahead", [&] {
      std::vector<Eigen::Vector2d> line;
      const auto append = [&line](const std::string& lane) {
        for (const libsumo::TraCIPosition& p : api::Lane::getShape(lane).value) {
          const Eigen::Vector2d q(p.x, p.y);
          if (line.empty() || (line.back() - q).norm() > 1e-6) line.push_back(q);
        }
      };
      const std::string lane = api::Vehicle::getLaneID(id);
      if (lane.empty()) return line;
      if (lane[0] == ':') {  // inside a junction, where SUMO lists no best lanes
        for (const std::string& l : LanesFromJunction(id, lane)) append(l);
        return line;
      }
      // The route's lanes ahead (SUMO's best lanes for the route), the junction's between them.
      std::vector<std::string> ahead{lane};
      for (const libsumo::TraCIBestLanesData& best : api::Vehicle::getBestLanes(id)) {
        if (best.laneID != lane || best.continuationLanes.empty()) continue;
        ahead.assign(best.continuationLanes.begin(), best.continuationLanes.end());
        if (ahead.front() != lane) ahead.insert(ahead.begin(), lane);
        break;
      }
      for (std::size_t i = 0; i < ahead.size(); ++i) {
        if (ahead[i].empty()) continue;
        append(ahead[i]);
        if (i + 1 == ahead.size() || ahead[i][0] == ':') continue;
        for (const libsumo::TraCIConnection& link : api::Lane::getLinks(ahead[i])) {
          if (link.approachedLane == ahead[i + 1] && !link.approachedInternal.empty()) {
            append(link.approachedInternal);
            break;
          }
        }
      }
      return line;
    });
  }

  double LanePosition(const std::string& id) override {
    return Call("vehicle '" + id + "': lane position",
                [&] { return api::Vehicle::getLanePosition(id); });
  }

  std::vector<std::string> Arrived() override {
    return Call("arrived vehicles", [] { return api::Simulation::getArrivedIDList(); });
  }

 private:
  // From an internal lane on: the junction's lanes up to the next normal one (an internal lane
  // leads to one lane only), then each edge left on the vehicle's route by the lane a link of
  // the lane before reaches (the first such), up to the route's end or a lane with no link on.
  static std::vector<std::string> LanesFromJunction(const std::string& id, std::string lane) {
    const std::vector<std::string> route = api::Vehicle::getRoute(id);
    std::size_t next = static_cast<std::size_t>(api::Vehicle::getRouteIndex(id)) + 1;
    std::vector<std::string> lanes{lane};
    for (int guard = 0; guard < 256; ++guard) {
      const std::vector<libsumo::TraCIConnection> links = api::Lane::getLinks(lane);
      std::string on;
      for (const libsumo::TraCIConnection& link : links) {
        if (lane[0] == ':' && on.empty()) on = link.approachedLane;
        if (lane[0] != ':' && next < route.size() &&
            api::Lane::getEdgeID(link.approachedLane) == route[next]) {
          on = link.approachedInternal.empty() ? link.approachedLane : link.approachedInternal;
          break;
        }
      }
      if (on.empty()) break;
      if (on[0] != ':') ++next;
      lanes.push_back(on);
      lane = on;
    }
    return lanes;
  }
  template <typename T>
  T Value(const libsumo::TraCIResults& values, int variable, const std::string& id) const {
    const auto it = values.find(variable);
    const auto typed = it == values.end() ? nullptr : std::dynamic_pointer_cast<T>(it->second);
    if (!typed)
      throw MakeError(backend_, ": vehicle '", id, "': subscription lacks variable ", variable);
    return *typed;
  }

  // Guard, but a call that failed because the TraCI relay cut the connection says why the relay
  // did (libtraci itself only sees "peer shutdown").
  template <typename F>
  auto Call(const std::string& what, F&& call) -> decltype(call()) {
    try {
      return Guard(backend_, what, std::forward<F>(call));
    } catch (const Error&) {
      const std::string why = connection_failure_ ? connection_failure_() : "";
      if (why.empty()) throw;
      throw MakeError(backend_, ": ", what, ": ", why);
    }
  }

  const char* backend_;
  std::function<std::string()> connection_failure_;
  std::function<void()> on_close_;
  std::map<std::string, SumoVehicleInfo> info_;
};

}  // namespace
}  // namespace codiff::sim
