#include "pipeline/opv2v.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "lidar/pcd_io.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/sumo_convert.h"

namespace codiff::pipeline {
namespace fs = std::filesystem;

namespace {

constexpr double kDeg = 180.0 / M_PI;
constexpr char kPointsMagic[8] = {'C', 'D', 'F', 'P', 'T', 'S', '1', '\n'};

std::string Stamp(std::int64_t tick) {
  char text[16];
  std::snprintf(text, sizeof(text), "%06lld", static_cast<long long>(tick));
  return text;
}

std::string Digest(const std::string& bytes) {
  char digest[17];
  std::snprintf(digest, sizeof(digest), "%016llx", static_cast<unsigned long long>(Fnv1a(bytes)));
  return digest;
}

// A YAML number that reads back to the same double (and no "-0.0").
void Number(YAML::Emitter* out, double value) {
  *out << config::FormatDouble(value == 0.0 ? 0.0 : value);
}

// "%.4f" through std::to_chars: several times faster than snprintf on 100k-point clouds.
void AppendFixed(std::string* out, float value) {
  char buffer[32];
  if (value > -5e-5f && value < 5e-5f) value = 0.0f;  // no "-0.0000"
  const auto result =
      std::to_chars(buffer, buffer + sizeof(buffer), value, std::chars_format::fixed, 4);
  out->append(buffer, result.ptr);
}

void Pose6(YAML::Emitter* out, const Eigen::Vector3d& position, double yaw) {
  const CarlaPose c = ToCarla(position, yaw);
  *out << YAML::Flow << YAML::BeginSeq;
  for (const double v : {c.x, c.y, c.z, 0.0, c.yaw_degrees, 0.0}) Number(out, v);
  *out << YAML::EndSeq;
}

std::string SidePoints(const lidar::PointCloud& cloud) {
  std::string out(kPointsMagic, sizeof(kPointsMagic));
  const auto n = static_cast<std::uint32_t>(cloud.size());
  out.append(reinterpret_cast<const char*>(&n), 4);
  out.append(reinterpret_cast<const char*>(cloud.ring.data()), std::size_t{2} * n);
  out.append(reinterpret_cast<const char*>(cloud.time.data()), std::size_t{4} * n);
  out.append(reinterpret_cast<const char*>(cloud.label.data()), std::size_t{4} * n);
  return out;
}

void ReadSidePoints(const std::string& path, lidar::PointCloud* cloud) {
  const std::string bytes = ReadFileOrThrow(path);
  const std::size_t n = cloud->size();
  if (bytes.size() != sizeof(kPointsMagic) + 4 + 10 * n ||
      std::memcmp(bytes.data(), kPointsMagic, sizeof(kPointsMagic)) != 0) {
    throw MakeError(path, ": not a codiff point side file for the ", n, " points of its PCD");
  }
  std::uint32_t count = 0;
  std::memcpy(&count, bytes.data() + sizeof(kPointsMagic), 4);
  if (count != n) throw MakeError(path, ": holds ", count, " points, its PCD ", n);
  const char* p = bytes.data() + sizeof(kPointsMagic) + 4;
  std::memcpy(cloud->ring.data(), p, 2 * n);
  std::memcpy(cloud->time.data(), p + 2 * n, 4 * n);
  std::memcpy(cloud->label.data(), p + 6 * n, 4 * n);
}

std::string AgentYaml(const CooperativeFrame& frame, const AgentFrame& agent) {
  YAML::Emitter out;
  out << YAML::BeginMap;
  out << YAML::Key << "RSU" << YAML::Value << (agent.kind == sim::AgentKind::kRsu);
  out << YAML::Key << "ego_speed" << YAML::Value;
  Number(&out, agent.speed * 3.6);
  out << YAML::Key << "lidar_pose" << YAML::Value;
  Pose6(&out, agent.lidar.position, agent.lidar.yaw);
  out << YAML::Key << "predicted_ego_pos" << YAML::Value;
  Pose6(&out, agent.vehicle.position, agent.vehicle.yaw);
  out << YAML::Key << "true_ego_pos" << YAML::Value;
  Pose6(&out, agent.vehicle.position, agent.vehicle.yaw);
  // The actors this agent's sweep hit, itself excluded.
  std::set<int> hit;
  for (const std::int32_t label : agent.cloud.label) {
    if (label >= 0 && label != agent.actor_uid) hit.insert(label);
  }
  out << YAML::Key << "vehicles" << YAML::Value << YAML::BeginMap;
  for (const sim::Actor& actor : frame.actors) {
    if (hit.count(actor.uid) == 0) continue;
    const Eigen::Vector3d ground = actor.center - Eigen::Vector3d(0, 0, actor.size.z() / 2);
    const CarlaPose c = ToCarla(ground, actor.yaw);
    out << YAML::Key << actor.uid << YAML::Value << YAML::BeginMap;
    out << YAML::Key << "angle" << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (const double v : {0.0, c.yaw_degrees, 0.0}) Number(&out, v);
    out << YAML::EndSeq;
    out << YAML::Key << "center" << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (const double v : {0.0, 0.0, actor.size.z() / 2}) Number(&out, v);
    out << YAML::EndSeq;
    out << YAML::Key << "extent" << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (const double v : {actor.size.x() / 2, actor.size.y() / 2, actor.size.z() / 2}) {
      Number(&out, v);
    }
    out << YAML::EndSeq;
    out << YAML::Key << "location" << YAML::Value << YAML::Flow << YAML::BeginSeq;
    for (const double v : {c.x, c.y, c.z}) Number(&out, v);
    out << YAML::EndSeq;
    out << YAML::Key << "speed" << YAML::Value;
    Number(&out, actor.speed * 3.6);
    out << YAML::EndMap;
  }
  out << YAML::EndMap << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

// `files`: every agent file of the frame with its size and checksum, so that a resumed run can
// tell a complete frame from a damaged one.
std::string WorldJson(const CooperativeFrame& frame, const nlohmann::ordered_json& files,
                      bool binary_pcd) {
  using Json = nlohmann::ordered_json;
  Json actors = Json::array();
  for (const sim::Actor& a : frame.actors) {
    actors.push_back({{"uid", a.uid},
                      {"id", a.id},
                      {"class", sim::ActorClassName(a.cls)},
                      {"center", {a.center.x(), a.center.y(), a.center.z()}},
                      {"size", {a.size.x(), a.size.y(), a.size.z()}},
                      {"yaw", a.yaw},
                      {"speed", a.speed}});
  }
  Json agents = Json::array();
  for (const AgentFrame& g : frame.agents) {
    agents.push_back(
        {{"id", g.id},
         {"kind", g.kind == sim::AgentKind::kRsu ? "rsu" : "vehicle"},
         {"actor_uid", g.actor_uid},
         {"lidar_pose",
          {g.lidar.position.x(), g.lidar.position.y(), g.lidar.position.z(), g.lidar.yaw}}});
  }
  Json world = {{"frame", "codiff world: x east, y north, z up, metres, radians"},
                {"tick", frame.tick},
                {"time", frame.time},
                {"actors", std::move(actors)},
                {"agents", std::move(agents)},
                {"pcd", binary_pcd ? "binary" : "ascii"},
                {"files", files}};
  return world.dump(1) + "\n";
}

}  // namespace

CarlaPose ToCarla(const Eigen::Vector3d& position, double yaw) {
  return {position.x(), -position.y(), position.z(), -yaw * kDeg};
}

void FromCarla(const CarlaPose& carla, Eigen::Vector3d* position, double* yaw) {
  *position = {carla.x, -carla.y, carla.z};
  *yaw = sim::WrapAngle(-carla.yaw_degrees / kDeg);
}

std::string EncodeOpv2vPcd(const lidar::PointCloud& cloud, bool binary) {
  std::string out =
      "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\n"
      "TYPE F F F U\nCOUNT 1 1 1 1\nWIDTH " +
      std::to_string(cloud.size()) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " +
      std::to_string(cloud.size()) + "\nDATA " + (binary ? "binary" : "ascii") + "\n";
  out.reserve(out.size() + cloud.size() * (binary ? 16 : 36));
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const auto level =
        static_cast<std::uint32_t>(std::lround(std::clamp(cloud.intensity[i], 0.0f, 1.0f) * 255));
    const std::uint32_t rgb = (level << 16) | (level << 8) | level;
    // CARLA's sensor frame is left-handed like its world (x forward, y right): y flips here.
    const float x = cloud.x[i], y = -cloud.y[i], z = cloud.z[i];
    if (binary) {
      for (const float v : {x, y, z}) {
        out.append(reinterpret_cast<const char*>(&v), 4);
      }
      out.append(reinterpret_cast<const char*>(&rgb), 4);
    } else {
      for (const float v : {x, y, z}) {
        AppendFixed(&out, v);
        out.push_back(' ');
      }
      char buffer[16];
      out.append(buffer, std::to_chars(buffer, buffer + sizeof(buffer), rgb).ptr);
      out.push_back('\n');
    }
  }
  return out;
}

Opv2vWriter::Opv2vWriter(const std::string& root, const std::string& split,
                         const sim::Scenario& scenario, const Opv2vOptions& options)
    : dir_(root + "/" + split + "/" + scenario.name), scenario_(scenario), options_(options) {
  if (split != "train" && split != "validate" && split != "test") {
    throw MakeError("--split: expected train | validate | test, got '", split, "'");
  }
  std::error_code error;
  fs::create_directories(dir_, error);
  if (error) throw MakeError(dir_, ": cannot create the dataset folder: ", error.message());
  // A run that was killed may have left temporary files behind: they are never complete.
  for (const auto& entry : fs::recursive_directory_iterator(dir_)) {
    if (entry.is_regular_file() &&
        entry.path().filename().string().find(".tmp.") != std::string::npos) {
      fs::remove(entry.path(), error);
    }
  }
  CheckSameRun();
  WriteFileAtomically(dir_ + "/data_protocol.yaml", sim::ToYaml(scenario_));
}

namespace {

// A scenario's YAML as two runs of it compare: the frame count left out (it may grow), the
// network's input files by name only (a moved or re-cloned checkout holds the same files at
// another absolute path).
std::string ComparableScenario(YAML::Node root) {
  const auto by_name = [](YAML::Node node, const char* key) {
    if (node.IsMap() && node[key].IsScalar()) {
      node[key] = fs::path(node[key].as<std::string>()).filename().string();
    }
  };
  root["frames"] = 0;
  YAML::Node network = root["network"];
  by_name(network, "file");
  if (network.IsMap()) {
    for (const char* key : {"nodes", "edges", "connections", "tllogics"}) {
      by_name(network["plain"], key);
    }
  }
  YAML::Emitter out;
  out << root;
  return std::string(out.c_str());
}

// The scenario a folder's earlier run wrote to `protocol`, which must read back with its seed.
YAML::Node ReadEarlierScenario(const std::string& dir, const std::string& protocol) {
  YAML::Node before;
  try {
    before = config::ParseYaml(ReadFileOrThrow(protocol), protocol);
    if (!before.IsMap() || !before["random_seed"].IsScalar()) {
      throw MakeError(protocol, ": expected a scenario with a random_seed");
    }
    before["random_seed"].as<std::int64_t>();
  } catch (const std::exception& e) {
    throw MakeError(dir, ": cannot resume, its data_protocol.yaml does not read back (", e.what(),
                    "); use another --out or remove the folder");
  }
  return before;
}

// Refuses a folder whose first readable frame holds PCDs of the other encoding.
void CheckSamePcdEncoding(const std::string& dir, bool binary_pcd) {
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("world_", 0) != 0 || entry.path().extension() != ".json") continue;
    std::string pcd;
    try {
      pcd = nlohmann::json::parse(ReadFileOrThrow(entry.path().string())).value("pcd", "");
    } catch (const std::exception&) {
      continue;  // a damaged frame: Check() has it written again
    }
    const std::string wanted = binary_pcd ? "binary" : "ascii";
    if (!pcd.empty() && pcd != wanted) {
      throw MakeError(dir, ": holds ", pcd, " PCDs, this run writes ", wanted,
                      " (--binary-pcd); use another --out or remove the folder");
    }
    break;
  }
}

// Whether an earlier run left frames in `dir`: a frame's world file, or any file in an agent's
// folder (the temporary files of a killed run are removed before this is asked).
bool HoldsFrames(const std::string& dir) {
  for (auto it = fs::recursive_directory_iterator(dir); it != fs::recursive_directory_iterator();
       ++it) {
    if (!it->is_regular_file()) continue;
    if (it.depth() > 0 || it->path().filename().string().rfind("world_", 0) == 0) return true;
  }
  return false;
}

}  // namespace

void Opv2vWriter::CheckSameRun() const {
  // A folder may be resumed or extended only by the run that started it: same effective scenario
  // (seed included; the frame count may grow) and the same PCD encoding. Its data_protocol.yaml
  // (written before any frame) is what tells: frames without it may be of any seed.
  const std::string protocol = dir_ + "/data_protocol.yaml";
  if (!fs::is_regular_file(protocol)) {
    if (!HoldsFrames(dir_)) return;
    throw MakeError(dir_,
                    ": holds frames but no data_protocol.yaml saying which scenario and seed made "
                    "them (this run could mix its frames with another run's); use another --out "
                    "or remove the folder");
  }
  // The two scenarios are compared as YAML trees, not re-parsed: parsing checks that the network's
  // input files exist.
  const YAML::Node before = ReadEarlierScenario(dir_, protocol);
  const YAML::Node now = config::ParseYaml(sim::ToYaml(scenario_), "the effective scenario");
  const std::string before_seed = before["random_seed"].as<std::string>();
  if (before_seed != now["random_seed"].as<std::string>()) {
    throw MakeError(dir_, ": holds frames of seed ", before_seed, ", this run has seed ",
                    scenario_.random_seed, "; use another --out or remove the folder");
  }
  if (ComparableScenario(YAML::Clone(before)) != ComparableScenario(YAML::Clone(now))) {
    throw MakeError(
        dir_, ": holds frames of another scenario (its data_protocol.yaml differs from ",
        scenario_.name, "'s effective scenario); use another --out or remove the folder");
  }
  CheckSamePcdEncoding(dir_, options_.binary_pcd);
}

std::string Opv2vWriter::AgentDir(int id) const { return dir_ + "/" + std::to_string(id); }

FrameState Opv2vWriter::Check(std::int64_t tick, const std::vector<int>& agent_ids) const {
  const std::string stamp = Stamp(tick);
  const std::string world_path = dir_ + "/world_" + stamp + ".json";
  if (!fs::is_regular_file(world_path)) return FrameState::kMissing;
  nlohmann::json world;
  try {
    world = nlohmann::json::parse(ReadFileOrThrow(world_path));
    std::set<std::string> expected;
    for (const int id : agent_ids) {
      for (const char* suffix : {".pcd", "_points.bin", ".yaml"}) {
        expected.insert(std::to_string(id) + "/" + stamp + suffix);
      }
    }
    std::set<std::string> listed;
    for (const auto& f : world.at("files")) {
      const std::string relative = f.at("file").get<std::string>();
      const std::string path = dir_ + "/" + relative;
      std::error_code error;
      const auto size = fs::file_size(path, error);
      if (error || size != f.at("bytes").get<std::uint64_t>()) return FrameState::kDamaged;
      if (Digest(ReadFileOrThrow(path)) != f.at("fnv1a64").get<std::string>()) {
        return FrameState::kDamaged;
      }
      listed.insert(relative);
    }
    if (listed != expected) return FrameState::kDamaged;
  } catch (const std::exception&) {
    return FrameState::kDamaged;  // unreadable or from an older writer: written again
  }
  return FrameState::kComplete;
}

void Opv2vWriter::Write(const CooperativeFrame& frame) {
  const std::string stamp = Stamp(frame.tick);
  nlohmann::ordered_json files = nlohmann::ordered_json::array();
  auto write = [&](const AgentFrame& agent, const std::string& suffix, const std::string& bytes) {
    const std::string relative = std::to_string(agent.id) + "/" + stamp + suffix;
    WriteFileAtomically(dir_ + "/" + relative, bytes);
    files.push_back({{"file", relative}, {"bytes", bytes.size()}, {"fnv1a64", Digest(bytes)}});
  };
  for (const AgentFrame& agent : frame.agents) {
    fs::create_directories(AgentDir(agent.id));
    write(agent, ".pcd", EncodeOpv2vPcd(agent.cloud, options_.binary_pcd));
    write(agent, "_points.bin", SidePoints(agent.cloud));
  }
  for (const AgentFrame& agent : frame.agents) write(agent, ".yaml", AgentYaml(frame, agent));
  // Last: the file whose presence (and checksums) marks the frame complete.
  WriteFileAtomically(dir_ + "/world_" + stamp + ".json",
                      WorldJson(frame, files, options_.binary_pcd));
}

std::uint64_t Opv2vWriter::WriteManifest(std::int64_t ticks, std::int64_t seed) const {
  using Json = nlohmann::ordered_json;
  std::vector<fs::path> files;
  for (const auto& entry : fs::recursive_directory_iterator(dir_)) {
    if (!entry.is_regular_file()) continue;
    const std::string name = entry.path().filename().string();
    if (name == "manifest.json" || name.find(".tmp.") != std::string::npos) continue;
    files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  Json list = Json::array();
  std::uint64_t agent_bytes = 0;
  std::set<std::string> agents;
  for (const fs::path& path : files) {
    const std::string bytes = ReadFileOrThrow(path.string());
    const std::string relative = fs::relative(path, dir_).string();
    list.push_back({{"file", relative}, {"bytes", bytes.size()}, {"fnv1a64", Digest(bytes)}});
    if (relative.find('/') != std::string::npos) {
      agent_bytes += bytes.size();
      agents.insert(relative.substr(0, relative.find('/')));
    }
  }
  Json manifest = {{"format", "OPV2V / V2XSet layout, written by codiff"},
                   {"scenario", scenario_.name},
                   {"seed", seed},
                   {"frames", ticks},
                   {"agents", std::vector<std::string>(agents.begin(), agents.end())},
                   {"pcd", options_.binary_pcd ? "binary" : "ascii"},
                   {"agent_file_bytes", agent_bytes},
                   {"files", std::move(list)},
                   {"effective_scenario", sim::ToYaml(scenario_)}};
  WriteFileAtomically(dir_ + "/manifest.json", manifest.dump(1) + "\n");
  return agent_bytes;
}

namespace {

std::vector<double> Numbers(const YAML::Node& node, std::size_t n, const std::string& file,
                            const std::string& field) {
  if (!node || !node.IsSequence() || node.size() != n) {
    throw MakeError(file, ": '", field, "': expected a list of ", n, " numbers");
  }
  std::vector<double> out;
  for (const auto& v : node) {
    try {
      out.push_back(v.as<double>());
    } catch (const YAML::Exception&) {
      throw MakeError(file, ": '", field, "': expected numbers");
    }
    if (!std::isfinite(out.back())) {
      throw MakeError(file, ": '", field, "': expected finite numbers, got ", out.back());
    }
  }
  return out;
}

sim::PlanarPose PoseFrom(const YAML::Node& node, const std::string& file,
                         const std::string& field) {
  const std::vector<double> v = Numbers(node, 6, file, field);
  sim::PlanarPose pose;
  FromCarla({v[0], v[1], v[2], v[4]}, &pose.position, &pose.yaw);
  return pose;
}

// Vehicle `uid` of an agent's YAML (`field`: "vehicles.UID"), its box and speed in codiff's frame.
sim::Actor ActorFrom(const YAML::Node& v, int uid, const std::string& yaml_path,
                     const std::string& field) {
  if (!v.IsMap()) throw MakeError(yaml_path, ": '", field, "': expected a mapping");
  // Strict, as a scenario's fields: a speed of the wrong type is an error, not 0. No Finish():
  // OpenCOOD's files hold keys codiff does not read.
  config::YamlReader fields(v, yaml_path, field);
  double speed_kmh = 0.0;
  fields.Visit("speed", &speed_kmh);
  const std::vector<double> location = Numbers(v["location"], 3, yaml_path, field + ".location");
  const std::vector<double> center = Numbers(v["center"], 3, yaml_path, field + ".center");
  const std::vector<double> angle = Numbers(v["angle"], 3, yaml_path, field + ".angle");
  const std::vector<double> extent = Numbers(v["extent"], 3, yaml_path, field + ".extent");
  sim::Actor actor;
  actor.uid = uid;
  actor.id = std::to_string(uid);
  for (int k = 0; k < 3; ++k) {
    if (!(extent[k] > 0.0) || extent[k] > 50.0) {
      throw MakeError(yaml_path, ": '", field, ".extent': expected half sizes in (0, 50] m, got ",
                      extent[k]);
    }
  }
  // The box centre as OpenCOOD's project_world_objects places it: location + center, both
  // taken in the world frame (the offset is not rotated by the vehicle's yaw).
  FromCarla({location[0] + center[0], location[1] + center[1], location[2] + center[2], angle[1]},
            &actor.center, &actor.yaw);
  actor.size = 2.0 * Eigen::Vector3d(extent[0], extent[1], extent[2]);
  actor.speed = speed_kmh / 3.6;
  actor.velocity = actor.speed * Eigen::Vector3d(std::cos(actor.yaw), std::sin(actor.yaw), 0);
  return actor;
}

}  // namespace

AgentFrame ParseOpv2vAgentYaml(const std::string& text, const std::string& yaml_path, int id,
                               std::map<int, sim::Actor>* actors) {
  const YAML::Node root = config::ParseYaml(text, yaml_path);
  if (!root.IsMap()) throw MakeError(yaml_path, ": expected a mapping");
  // RSU and ego_speed strictly typed ("RSU: maybe" is an error, not false); it also refuses
  // repeated keys.
  config::YamlReader fields(root, yaml_path, "");
  bool rsu = false;
  double ego_speed_kmh = 0.0;
  fields.Visit("RSU", &rsu);
  fields.Visit("ego_speed", &ego_speed_kmh);
  AgentFrame agent;
  agent.id = id;
  agent.kind = rsu || id < 0 ? sim::AgentKind::kRsu : sim::AgentKind::kVehicle;
  agent.lidar = PoseFrom(root["lidar_pose"], yaml_path, "lidar_pose");
  agent.vehicle = root["true_ego_pos"] ? PoseFrom(root["true_ego_pos"], yaml_path, "true_ego_pos")
                                       : agent.lidar;
  agent.speed = ego_speed_kmh / 3.6;
  const YAML::Node vehicles = root["vehicles"];
  if (vehicles && !vehicles.IsMap()) throw MakeError(yaml_path, ": 'vehicles': expected a mapping");
  if (vehicles) config::RejectRepeatedKeys(vehicles, yaml_path, "vehicles");
  for (const auto& entry : vehicles) {
    int uid = 0;
    try {
      uid = entry.first.as<int>();
    } catch (const YAML::Exception&) {
      throw MakeError(yaml_path, ": 'vehicles': ids must be integers");
    }
    actors->emplace(uid,
                    ActorFrom(entry.second, uid, yaml_path, "vehicles." + std::to_string(uid)));
  }
  // OPV2V names a CAV's folder by its vehicle id; codiff's world side file overrides this.
  agent.actor_uid = agent.kind == sim::AgentKind::kVehicle ? id : -1;
  return agent;
}

namespace {

AgentFrame ReadAgent(const std::string& dir, int id, const std::string& stamp,
                     std::map<int, sim::Actor>* actors) {
  const std::string yaml_path = dir + "/" + stamp + ".yaml";
  AgentFrame agent = ParseOpv2vAgentYaml(ReadFileOrThrow(yaml_path), yaml_path, id, actors);
  const std::string pcd_path = dir + "/" + stamp + ".pcd";
  if (!fs::is_regular_file(pcd_path)) throw MakeError(pcd_path, ": missing (its YAML exists)");
  agent.cloud = lidar::ReadPcd(pcd_path);
  // Back from CARLA's left-handed sensor frame (y right) to codiff's L (y left).
  for (float& y : agent.cloud.y) y = -y;
  const std::string side = dir + "/" + stamp + "_points.bin";
  if (fs::is_regular_file(side)) ReadSidePoints(side, &agent.cloud);
  agent.cloud.pose = agent.lidar;
  return agent;
}

void ReadWorldSideFile(const std::string& path, CooperativeFrame* frame) {
  nlohmann::json world;
  try {
    world = nlohmann::json::parse(ReadFileOrThrow(path));
    frame->actors.clear();
    for (const auto& a : world.at("actors")) {
      sim::Actor actor;
      actor.uid = a.at("uid").get<int>();
      actor.id = a.at("id").get<std::string>();
      if (!sim::ParseActorClass(a.at("class").get<std::string>(), &actor.cls)) {
        throw MakeError(path, ": unknown class '", a.at("class").get<std::string>(), "'");
      }
      const auto c = a.at("center").get<std::vector<double>>();
      const auto s = a.at("size").get<std::vector<double>>();
      if (c.size() != 3 || s.size() != 3) throw MakeError(path, ": center and size need 3 numbers");
      actor.center = {c[0], c[1], c[2]};
      actor.size = {s[0], s[1], s[2]};
      actor.yaw = a.at("yaw").get<double>();
      actor.speed = a.at("speed").get<double>();
      actor.velocity = actor.speed * Eigen::Vector3d(std::cos(actor.yaw), std::sin(actor.yaw), 0);
      frame->actors.push_back(actor);
    }
    for (const auto& g : world.at("agents")) {
      for (AgentFrame& agent : frame->agents) {
        if (agent.id == g.at("id").get<int>()) agent.actor_uid = g.at("actor_uid").get<int>();
      }
    }
    frame->time = world.at("time").get<double>();
  } catch (const nlohmann::json::exception& e) {
    throw MakeError(path, ": malformed codiff world file: ", e.what());
  }
}

// The agents' ids, from the folder's sub-folders: vehicles ascending (the first is the ego), then
// RSUs (-1, -2, ...).
std::vector<int> AgentIds(const std::string& scenario_dir) {
  std::vector<int> ids;
  for (const auto& entry : fs::directory_iterator(scenario_dir)) {
    if (!entry.is_directory()) continue;
    const std::string name = entry.path().filename().string();
    char* end = nullptr;
    const long id = std::strtol(name.c_str(), &end, 10);
    if (name.empty() || *end != '\0') {
      throw MakeError(entry.path().string(), ": agent folders must be named by integer id");
    }
    ids.push_back(static_cast<int>(id));
  }
  if (ids.empty()) throw MakeError(scenario_dir, ": no agent folders");
  std::sort(ids.begin(), ids.end(), [](int a, int b) {
    if ((a < 0) != (b < 0)) return a >= 0;
    return a < 0 ? a > b : a < b;
  });
  return ids;
}

// The timestamps of agent `id`'s frames (its YAML files), sorted.
std::vector<std::string> StampsOf(const std::string& scenario_dir, int id) {
  std::vector<std::string> stamps;
  for (const auto& entry : fs::directory_iterator(scenario_dir + "/" + std::to_string(id))) {
    const std::string name = entry.path().filename().string();
    if (entry.path().extension() == ".yaml" && name.find("additional") == std::string::npos) {
      stamps.push_back(entry.path().stem().string());
    }
  }
  std::sort(stamps.begin(), stamps.end());
  return stamps;
}

// The frames' timestamps, which every agent must have: a missing one names the agent whose file
// is missing, not another one.
std::vector<std::string> CommonStamps(const std::string& scenario_dir,
                                      const std::vector<int>& ids) {
  std::map<int, std::vector<std::string>> agent_stamps;
  std::set<std::string> all;
  for (const int id : ids) {
    agent_stamps[id] = StampsOf(scenario_dir, id);
    all.insert(agent_stamps[id].begin(), agent_stamps[id].end());
  }
  const std::vector<std::string> stamps(all.begin(), all.end());
  for (const int id : ids) {
    if (agent_stamps[id] == stamps) continue;
    const std::string& missing = *std::find_if(stamps.begin(), stamps.end(), [&](const auto& s) {
      return !std::binary_search(agent_stamps[id].begin(), agent_stamps[id].end(), s);
    });
    int other = id;
    for (const int o : ids) {
      if (std::binary_search(agent_stamps[o].begin(), agent_stamps[o].end(), missing)) other = o;
    }
    throw MakeError(scenario_dir, "/", id, "/", missing, ".yaml: missing (agent ", other,
                    " has frame ", missing, ")");
  }
  return stamps;
}

// Every agent's frame of timestamp `stamp`, with the actors they saw and the world's side file.
CooperativeFrame ReadFrame(const std::string& scenario_dir, const std::vector<int>& ids,
                           const std::string& stamp) {
  CooperativeFrame frame;
  frame.tick = std::strtoll(stamp.c_str(), nullptr, 10);
  frame.time = 0.1 * static_cast<double>(frame.tick);
  std::map<int, sim::Actor> seen;
  for (const int id : ids) {
    frame.agents.push_back(ReadAgent(scenario_dir + "/" + std::to_string(id), id, stamp, &seen));
  }
  for (auto& [uid, actor] : seen) frame.actors.push_back(actor);
  const std::string world = scenario_dir + "/world_" + stamp + ".json";
  if (fs::is_regular_file(world)) ReadWorldSideFile(world, &frame);
  for (AgentFrame& agent : frame.agents) agent.cloud.stamp = frame.time;
  return frame;
}

}  // namespace

std::vector<CooperativeFrame> ReadOpv2vScenario(const std::string& scenario_dir) {
  if (!fs::is_directory(scenario_dir)) throw MakeError(scenario_dir, ": not a folder");
  const std::vector<int> ids = AgentIds(scenario_dir);
  std::vector<CooperativeFrame> frames;
  for (const std::string& stamp : CommonStamps(scenario_dir, ids)) {
    frames.push_back(ReadFrame(scenario_dir, ids, stamp));
  }
  return frames;
}

}  // namespace codiff::pipeline
