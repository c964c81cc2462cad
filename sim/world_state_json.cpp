#include "sim/world_state_json.h"

#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>

namespace codiff::sim {

namespace {
// The double nearest to the decimal rounding, so that the JSON shows the short decimal form.
double Round(double value, int decimals) {
  char text[64];
  std::snprintf(text, sizeof(text), "%.*f", decimals, value);
  const double rounded = std::strtod(text, nullptr);
  return rounded == 0.0 ? 0.0 : rounded;  // no "-0.0"
}
double Metres(double value) { return Round(value, 3); }
double Radians(double value) { return Round(value, 6); }
}  // namespace

std::string ToJsonLine(const WorldState& world) {
  using Json = nlohmann::ordered_json;
  Json actors = Json::array();
  for (const Actor& a : world.actors) {
    actors.push_back(
        {{"id", a.id},
         {"uid", a.uid},
         {"class", ActorClassName(a.cls)},
         {"center", {Metres(a.center.x()), Metres(a.center.y()), Metres(a.center.z())}},
         {"size", {Metres(a.size.x()), Metres(a.size.y()), Metres(a.size.z())}},
         {"yaw", Radians(a.yaw)},
         {"speed", Metres(a.speed)}});
  }
  Json agents = Json::array();
  for (const Agent& g : world.agents) {
    Json agent = {{"id", g.id}, {"kind", g.kind == AgentKind::kRsu ? "rsu" : "vehicle"}};
    if (g.kind == AgentKind::kVehicle) agent["actor_id"] = g.actor_id;
    const Eigen::Vector3d& p = g.lidar.position;
    agent["pose"] = {Metres(p.x()), Metres(p.y()), Metres(p.z()), Radians(g.lidar.yaw)};
    agents.push_back(std::move(agent));
  }
  Json line = {{"t", Round(world.time, 6)},
               {"tick", world.tick},
               {"actors", std::move(actors)},
               {"agents", std::move(agents)}};
  return line.dump();
}

}  // namespace codiff::sim
