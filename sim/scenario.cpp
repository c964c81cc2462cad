#include "sim/scenario.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "sim/base/error.h"
#include "sim/world_state.h"

namespace codiff::sim {
namespace fs = std::filesystem;

namespace {

// Collects the scenario's file name into every message of one validation pass.
class Checker {
 public:
  explicit Checker(const Scenario& s)
      : Checker(s.source_file.empty() ? "<scenario>" : s.source_file) {}
  explicit Checker(std::string file) : file_(std::move(file)) {}

  void Require(bool ok, const std::string& field, const std::string& expectation) const {
    if (!ok) throw MakeError(file_, ": '", field, "': expected ", expectation);
  }
  void Positive(double value, const std::string& field) const {
    Require(value > 0.0, field, "a value > 0, got " + config::FormatDouble(value));
  }
  void NonNegative(double value, const std::string& field) const {
    Require(value >= 0.0, field, "a value >= 0, got " + config::FormatDouble(value));
  }
  void OneOf(const std::string& value, const std::vector<std::string>& allowed,
             const std::string& field) const {
    if (std::find(allowed.begin(), allowed.end(), value) != allowed.end()) return;
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "" : " | ") + a;
    Require(false, field, "one of " + list + ", got '" + value + "'");
  }
  void FileExists(const std::string& path, const std::string& field) const {
    std::error_code error;  // a name too long for the OS is no file either, not an exception
    Require(fs::is_regular_file(path, error), field, "an existing file, '" + path + "' is not one");
  }

 private:
  std::string file_;
};

// A run of a million ticks is a day of simulated traffic at SUMO's default step; a delay of a
// minute is already longer than any message is worth keeping.
constexpr int kMaxFrames = 1000000;
constexpr double kMaxDelayMs = 60000.0;

void ValidateNetwork(const Scenario& s, const Checker& check) {
  const NetworkConfig& n = s.network;
  check.OneOf(n.kind, {"grid", "spider", "random", "plain", "file"}, "network.kind");
  check.Require(n.lanes >= 1 && n.lanes <= 8, "network.lanes", "1..8 lanes per direction");
  check.Positive(n.speed_limit, "network.speed_limit");
  check.Require(std::isfinite(n.rotation_deg) && std::abs(n.rotation_deg) <= 360,
                "network.rotation_deg", "degrees in [-360, 360]");
  if (n.kind == "grid") {
    // netgenerate takes minutes and SUMO gigabytes for some 10 000 junctions: beyond a city
    // district is not a scene the LiDAR can cover either.
    check.Require(n.grid.x_number >= 2 && n.grid.x_number <= 100, "network.grid.x_number",
                  "2..100 junctions");
    check.Require(n.grid.y_number >= 1 && n.grid.y_number <= 100, "network.grid.y_number",
                  "1..100 junctions");
    check.Require(n.grid.x_length >= 10, "network.grid.x_length", "a block length >= 10 m");
    check.Require(n.grid.y_length >= 10, "network.grid.y_length", "a block length >= 10 m");
    check.NonNegative(n.grid.attach_length, "network.grid.attach_length");
  } else if (n.kind == "spider") {
    check.Require(n.spider.arms >= 3 && n.spider.arms <= 64, "network.spider.arms", "3..64 arms");
    check.Require(n.spider.circles >= 1 && n.spider.circles <= 100, "network.spider.circles",
                  "1..100 circles");
    check.Require(n.spider.space_radius >= 10, "network.spider.space_radius", "a radius >= 10 m");
  } else if (n.kind == "random") {
    check.Require(n.random.iterations >= 1 && n.random.iterations <= 10000,
                  "network.random.iterations", "1..10000 iterations (one edge each)");
    check.Require(n.random.bidi_probability >= 0 && n.random.bidi_probability <= 1,
                  "network.random.bidi_probability", "a probability in [0, 1]");
    check.Require(n.random.min_distance >= 10, "network.random.min_distance", "a distance >= 10 m");
    check.Require(n.random.max_distance > n.random.min_distance, "network.random.max_distance",
                  "a distance > network.random.min_distance");
  } else if (n.kind == "plain") {
    check.Require(!n.plain.nodes.empty(), "network.plain.nodes", "a node file");
    check.Require(!n.plain.edges.empty(), "network.plain.edges", "an edge file");
    check.FileExists(ResolvePath(s, n.plain.nodes), "network.plain.nodes");
    check.FileExists(ResolvePath(s, n.plain.edges), "network.plain.edges");
    if (!n.plain.connections.empty()) {
      check.FileExists(ResolvePath(s, n.plain.connections), "network.plain.connections");
    }
    if (!n.plain.tllogics.empty()) {
      check.FileExists(ResolvePath(s, n.plain.tllogics), "network.plain.tllogics");
    }
  } else if (n.kind == "file") {
    check.Require(!n.file.empty(), "network.file", "a .net.xml file");
    check.FileExists(ResolvePath(s, n.file), "network.file");
  }
}

void ValidateDemand(const DemandConfig& d, const Checker& check) {
  check.Require(d.period >= 0, "demand.period",
                "s between random departures > 0 (0: none, in a closed-loop scene), got " +
                    config::FormatDouble(d.period));
  check.Positive(d.end, "demand.end");
  check.Require(d.fringe_factor >= 1, "demand.fringe_factor", "a factor >= 1");
  check.NonNegative(d.min_distance, "demand.min_distance");
  check.Require(d.warmup >= 0 && d.warmup <= kMaxWarmupSeconds, "demand.warmup",
                "0 to " + std::to_string(static_cast<int>(kMaxWarmupSeconds)) +
                    " s (an hour fills any network), got " + config::FormatDouble(d.warmup));
  const VehicleMix& m = d.mix;
  const double shares[] = {m.passenger, m.van, m.truck, m.bus, m.motorcycle, m.bicycle};
  const char* names[] = {"passenger", "van", "truck", "bus", "motorcycle", "bicycle"};
  double total = 0.0;
  for (int i = 0; i < 6; ++i) {
    check.NonNegative(shares[i], std::string("demand.mix.") + names[i]);
    total += shares[i];
  }
  check.Require(total > 0, "demand.mix", "at least one class with a share > 0");
}

void ValidateAgents(const Scenario& s, const Checker& check) {
  const AgentsConfig& a = s.agents;
  check.Require(a.connected_vehicles >= 0 && a.connected_vehicles <= 64,
                "agents.connected_vehicles", "0..64 connected vehicles");
  check.Require(a.connected_vehicles > 0 || !s.rsus.empty(), "agents.connected_vehicles",
                "at least one connected vehicle or one RSU");
  check.Require(!a.classes.empty() || a.connected_vehicles == 0, "agents.classes",
                "at least one eligible actor class");
  for (std::size_t i = 0; i < a.classes.size(); ++i) {
    ActorClass parsed = ActorClass::kCar;
    check.Require(
        ParseActorClass(a.classes[i], &parsed), "agents.classes[" + std::to_string(i) + "]",
        "one of car | van | truck | bus | motorcycle | bicycle, got '" + a.classes[i] + "'");
  }
  check.Require(
      a.ids.empty() || a.ids.size() == static_cast<std::size_t>(a.connected_vehicles), "agents.ids",
      "one SUMO id per connected vehicle (" + std::to_string(a.connected_vehicles) + "), or none");
  check.OneOf(a.selection, {"cluster", "random"}, "agents.selection");
  check.OneOf(a.replacement, {"on_leave", "out_of_range"}, "agents.replacement");
  check.Positive(a.comm_range, "agents.comm_range");
  check.Require(a.mount.z > 0 && a.mount.z < 10, "agents.mount.z", "a height in (0, 10) m");
  for (std::size_t i = 0; i < s.rsus.size(); ++i) {
    const RsuConfig& r = s.rsus[i];
    const std::string field = "rsus[" + std::to_string(i) + "]";
    check.Require(!r.junction.empty(), field + ".junction", "a junction id");
    check.Require(r.offset.size() == 2, field + ".offset", "[east, north] in metres");
    check.Require(r.mast_height > 0 && r.mast_height < 30, field + ".mast_height",
                  "a height in (0, 30) m");
    check.Require(!r.face_junction || r.offset[0] != 0 || r.offset[1] != 0, field + ".offset",
                  "a non-zero offset when face_junction is true");
  }
}

void ValidateLidar(const LidarConfig& l, const Checker& check) {
  const LidarPhysics& p = l.physics;
  check.Require(p.random_dropoff >= 0 && p.random_dropoff < 1, "lidar.physics.random_dropoff",
                "a probability in [0, 1)");
  check.OneOf(p.weather, {"clear", "fog", "rain"}, "lidar.physics.weather");
  check.Require(p.attenuation == -1 || (p.attenuation >= 0 && p.attenuation < 1),
                "lidar.physics.attenuation", "-1 (the weather's) or [0, 1) per metre");
  check.Require(p.backscatter == -1 || (p.backscatter >= 0 && p.backscatter <= 1),
                "lidar.physics.backscatter", "-1 (the weather's) or a probability in [0, 1]");
  const WorldConfig& w = l.world;
  check.NonNegative(w.building_setback, "lidar.world.building_setback");
  check.Require(w.lot_size >= 4 && w.lot_size <= 200, "lidar.world.lot_size", "4..200 m");
  check.Require(w.min_height > 0 && w.max_height >= w.min_height, "lidar.world.max_height",
                "0 < min_height <= max_height");
}

}  // namespace

void ValidateChannel(const ChannelConfig& c, const std::string& file) {
  const Checker check(file);
  check.OneOf(c.noise, {"gaussian", "laplace"}, "channel.noise");
  check.OneOf(c.mode, {"per_frame", "fixed_bias"}, "channel.mode");
  check.NonNegative(c.sigma_t, "channel.sigma_t");
  check.NonNegative(c.sigma_r, "channel.sigma_r");
  check.OneOf(c.delay, {"none", "fixed", "uniform", "binomial"}, "channel.delay");
  check.Require(std::isfinite(c.delay_ms) && c.delay_ms >= 0 && c.delay_ms <= kMaxDelayMs,
                "channel.delay_ms", "0..60000 ms, got " + config::FormatDouble(c.delay_ms));
  check.Require(c.binomial_n >= 0 && c.binomial_n <= 100, "channel.binomial_n", "0..100 frames");
  check.Require(c.binomial_p >= 0 && c.binomial_p <= 1, "channel.binomial_p", "a probability");
  check.Require(c.loss >= 0 && c.loss <= 1, "channel.loss", "a probability in [0, 1]");
  check.NonNegative(c.range, "channel.range");
  check.Require(
      ChannelConfig::ValidLinkMbps(c.link_mbps), "channel.link_mbps",
      std::string(ChannelConfig::kLinkMbpsExpected) + ", got " + config::FormatDouble(c.link_mbps));
  ValidateAttackers(c.attackers, file);
}

namespace {

void ValidateEvaluation(const EvaluationConfig& e, const Checker& check) {
  check.Require(e.range.size() == 6 && e.range[0] < e.range[3] && e.range[1] < e.range[4] &&
                    e.range[2] < e.range[5],
                "evaluation.range", "[x_min, y_min, z_min, x_max, y_max, z_max] with min < max");
  check.Require(e.min_points >= 1, "evaluation.min_points", "at least 1 point");
}

// A [low, high] range drawn per seed, each value in [min, max].
void CheckSpan(const std::vector<double>& span, double min, double max, const std::string& field,
               const Checker& check) {
  const bool ok = span.size() == 2 && span[0] <= span[1] && span[0] >= min && span[1] <= max;
  check.Require(ok, field,
                "[low, high] with " + config::FormatDouble(min) +
                    " <= low <= high <= " + config::FormatDouble(max));
}

// An encounter's timing; `max_ego_speed` m/s is the highest the scene's manoeuvre allows.
void ValidateEncounter(const EncounterConfig& c, const std::string& block, double max_ego_speed,
                       const Checker& check) {
  CheckSpan(c.ego_speed, 1, max_ego_speed, block + ".ego_speed", check);
  CheckSpan(c.foe_speed, 1, 30, block + ".foe_speed", check);
  CheckSpan(c.arrival_gap, -10, 10, block + ".arrival_gap", check);
  check.Require(c.ego_distance >= 10 && c.ego_distance <= 200, block + ".ego_distance",
                "10..200 m (the arms are 250 m)");
}

// Settings of a typology other than the scene's are a contradiction, not ignored.
template <class Block>
void RequireOwnTypology(const DriveConfig& d, const std::optional<Block>& block,
                        const std::string& name, const Checker& check) {
  check.Require(!block || d.typology == name, "drive." + name,
                "no settings of another typology than drive.typology (" + d.typology + ")");
}

void ValidateTypology(const DriveConfig& d, const Checker& check) {
  if (d.typology == "stopped_lead") {
    const StoppedLeadConfig c = d.stopped_lead.value_or(StoppedLeadConfig{});
    CheckSpan(c.speed, 1, 40, "drive.stopped_lead.speed", check);
    CheckSpan(c.headway, 0.2, 5, "drive.stopped_lead.headway", check);
    CheckSpan(c.cut_out, 0.1, 10, "drive.stopped_lead.cut_out", check);
    check.Require(c.lead_distance >= 60 && c.lead_distance <= 900,
                  "drive.stopped_lead.lead_distance", "60..900 m (the road is 1000 m)");
  } else if (d.typology == "crossing") {
    const CrossingConfig c = d.crossing.value_or(CrossingConfig{});
    ValidateEncounter(c, "drive.crossing", 30, check);
    check.Require(c.building_setback == 0 || (c.building_setback >= 4 && c.building_setback <= 50),
                  "drive.crossing.building_setback", "0 (no buildings) or 4..50 m");
  } else if (d.typology == "left_turn") {
    ValidateEncounter(d.left_turn.value_or(LeftTurnConfig{}), "drive.left_turn", 20, check);
  } else {
    const PullOutConfig c = d.pull_out.value_or(PullOutConfig{});
    CheckSpan(c.ego_speed, 1, 30, "drive.pull_out.ego_speed", check);
    CheckSpan(c.time_to_reach, 0.2, 10, "drive.pull_out.time_to_reach", check);
    CheckSpan(c.puller_speed, 0.5, 15, "drive.pull_out.puller_speed", check);
    check.Require(c.lane_change >= 0.5 && c.lane_change <= 5, "drive.pull_out.lane_change",
                  "0.5..5 s");
    check.Require(c.parked >= 2 && c.parked <= 20, "drive.pull_out.parked", "2..20 trucks");
    check.Require(c.puller_distance >= 60 && c.puller_distance <= 600,
                  "drive.pull_out.puller_distance", "60..600 m (the road is 1000 m)");
  }
}

void ValidateDrive(const Scenario& s, const Checker& check) {
  const DriveConfig& d = s.drive;
  if (!d.enabled()) return;
  check.OneOf(d.typology, {"stopped_lead", "crossing", "left_turn", "pull_out"}, "drive.typology");
  RequireOwnTypology(d, d.stopped_lead, "stopped_lead", check);
  RequireOwnTypology(d, d.crossing, "crossing", check);
  RequireOwnTypology(d, d.left_turn, "left_turn", check);
  RequireOwnTypology(d, d.pull_out, "pull_out", check);
  check.Require(!s.agents.ids.empty() && s.agents.ids[0] == "ego", "agents.ids",
                "the scene's connected vehicles by name, 'ego' first");
  check.Require(d.followers >= 0 && d.followers <= 3, "drive.followers", "0..3 cars");
  check.Require(d.follower_headway >= 0.3 && d.follower_headway <= 5, "drive.follower_headway",
                "0.3..5 s");
  for (const std::string& id : ControlledVehicles(d)) {
    const auto& ids = s.agents.ids;
    check.Require(std::find(ids.begin(), ids.end(), id) != ids.end(), "agents.ids",
                  "every vehicle the planner drives among the connected ones ('" + id +
                      "' is missing; drive.followers: " + std::to_string(d.followers) + ")");
  }
  check.Require(s.demand.warmup == 0, "demand.warmup",
                "0 in a closed-loop scene (its vehicles enter at tick 0)");
  check.Require(s.sumo.time_to_teleport == -1, "sumo.time_to_teleport",
                "-1 in a closed-loop scene (a teleported vehicle would end its crash)");
  ValidateTypology(d, check);
}

}  // namespace

std::vector<std::string> ControlledVehicles(const DriveConfig& drive) {
  std::vector<std::string> ids{"ego"};
  for (int k = 1; k <= drive.followers; ++k) ids.push_back("follower_" + std::to_string(k));
  return ids;
}

void Validate(const Scenario& s) {
  const Checker check(s);
  check.Require(!s.name.empty() && s.name.find_first_of("/\\ ") == std::string::npos, "name",
                "a non-empty name without slashes or spaces");
  check.Require(s.random_seed >= 0, "random_seed", "a seed >= 0");
  check.Require(s.frames >= 1 && s.frames <= kMaxFrames, "frames", "1..1000000 ticks");
  ValidateNetwork(s, check);
  ValidateDemand(s.demand, check);
  check.Require(s.demand.period > 0 || s.drive.enabled(), "demand.period",
                "a value > 0, got " + config::FormatDouble(s.demand.period) +
                    " (0, no random trips, is for a closed-loop scene: drive.typology)");
  check.OneOf(s.sumo.backend, {"libsumo", "traci"}, "sumo.backend");
  check.Require(s.sumo.port >= 0 && s.sumo.port <= 65535, "sumo.port", "a port in 0..65535");
  check.Require(s.sumo.timeout > 0 && s.sumo.timeout <= 86400, "sumo.timeout",
                "a time in (0, 86400] s");
  check.Require(s.sumo.step > 0 && s.sumo.step <= 1, "sumo.step", "a step in (0, 1] s");
  check.Require(s.sumo.time_to_teleport == -1 || s.sumo.time_to_teleport > 0,
                "sumo.time_to_teleport", "a time > 0 s, or -1 to never teleport");
  ValidateAgents(s, check);
  ValidateLidar(s.lidar, check);
  ValidateChannel(s.channel, s.source_file.empty() ? "<scenario>" : s.source_file);
  // An attacker follows agents by id: connected vehicles 0 .. n - 1, roadside units -1, -2, ...
  const int vehicles = s.agents.connected_vehicles, rsus = static_cast<int>(s.rsus.size());
  for (std::size_t i = 0; i < s.channel.attackers.size(); ++i) {
    for (const int id : s.channel.attackers[i].agents) {
      check.Require(id < vehicles && id >= -rsus,
                    "channel.attackers[" + std::to_string(i) + "].agents",
                    "ids of the scenario's agents (vehicles 0.." + std::to_string(vehicles - 1) +
                        (rsus > 0 ? ", roadside units -1..-" + std::to_string(rsus) : "") +
                        "), got " + std::to_string(id));
    }
  }
  ValidateEvaluation(s.evaluation, check);
  ValidateDrive(s, check);
}

Scenario ParseScenario(const std::string& yaml_text, const std::string& file,
                       const std::string& base_dir) {
  Scenario scenario;
  config::YamlReader::ReadStruct(config::ParseYaml(yaml_text, file), file, "", &scenario);
  scenario.source_file = file;
  scenario.base_dir = base_dir;
  Validate(scenario);
  return scenario;
}

Scenario LoadScenario(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw MakeError(path, ": cannot open scenario file");
  std::stringstream text;
  text << in.rdbuf();
  const fs::path dir = fs::absolute(fs::path(path)).parent_path();
  return ParseScenario(text.str(), path, dir.string());
}

Scenario OverlayScenario(const Scenario& scenario, const std::string& yaml_text,
                         const std::string& source) {
  Scenario overlaid = scenario;
  const YAML::Node node = config::ParseYaml(yaml_text, source);
  if (node.IsNull()) return overlaid;  // no overrides
  config::YamlReader::OverlayStruct(node, source, "", &overlaid);
  Validate(overlaid);
  return overlaid;
}

std::string ToYaml(const Scenario& scenario) {
  // Paths become absolute, so that the effective copy loads from wherever it is written.
  Scenario effective = scenario;
  for (std::string* path :
       {&effective.network.file, &effective.network.plain.nodes, &effective.network.plain.edges,
        &effective.network.plain.connections, &effective.network.plain.tllogics}) {
    if (!path->empty()) *path = ResolvePath(scenario, *path);
  }
  return config::YamlWriter::WriteStruct(effective);
}

std::string ResolvePath(const Scenario& scenario, const std::string& path) {
  const fs::path p(path);
  if (p.is_absolute() || scenario.base_dir.empty()) return p.string();
  return (fs::path(scenario.base_dir) / p).lexically_normal().string();
}

}  // namespace codiff::sim
