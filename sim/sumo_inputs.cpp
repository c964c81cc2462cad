#include "sim/sumo_inputs.h"

#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "sim/base/config_io.h"
#include "sim/base/files.h"
#include "sim/base/process.h"

namespace codiff::sim {

namespace {

// Bump when the way files are generated changes, so that old cache entries miss.
constexpr const char* kGeneratorVersion = "codiff-sumo-inputs-1";

std::string Num(double value) { return config::FormatDouble(value); }

const std::string& SumoToolsDir() {
  static const std::string kDir = [] {
    // SUMO's python tools locate their own library through SUMO_HOME.
    if (std::getenv("SUMO_HOME") == nullptr) setenv("SUMO_HOME", "/usr/share/sumo", 0);
    return std::string(std::getenv("SUMO_HOME")) + "/tools";
  }();
  return kDir;
}

}  // namespace

const std::string& SumoVersion() {
  static const std::string kVersion = [] {
    const ProcessResult result = RunProcess({"sumo", "--version"});
    if (result.exit_code != 0) {
      throw Error("cannot run 'sumo --version': is SUMO installed? run tools/setup.sh");
    }
    return result.output.substr(0, result.output.find('\n'));
  }();
  return kVersion;
}

namespace {

std::vector<std::string> NetgenerateArgs(const NetworkConfig& n, std::int64_t seed) {
  std::vector<std::string> args{"netgenerate"};
  if (n.kind == "grid") {
    args.insert(args.end(), {"--grid", "--grid.x-number", std::to_string(n.grid.x_number),
                             "--grid.y-number", std::to_string(n.grid.y_number), "--grid.x-length",
                             Num(n.grid.x_length), "--grid.y-length", Num(n.grid.y_length),
                             "--grid.attach-length", Num(n.grid.attach_length)});
  } else if (n.kind == "spider") {
    args.insert(args.end(), {"--spider", "--spider.arm-number", std::to_string(n.spider.arms),
                             "--spider.circle-number", std::to_string(n.spider.circles),
                             "--spider.space-radius", Num(n.spider.space_radius)});
    if (n.spider.omit_center) args.emplace_back("--spider.omit-center");
  } else {
    args.insert(args.end(),
                {"--rand", "--rand.iterations", std::to_string(n.random.iterations),
                 "--rand.bidi-probability", Num(n.random.bidi_probability), "--rand.min-distance",
                 Num(n.random.min_distance), "--rand.max-distance", Num(n.random.max_distance),
                 "--seed", std::to_string(seed)});
  }
  args.insert(args.end(), {"--default.lanenumber", std::to_string(n.lanes), "--default.speed",
                           Num(n.speed_limit)});
  if (n.traffic_lights) args.insert(args.end(), {"--default-junction-type", "traffic_light"});
  return args;
}

// A network's build command and the parts of its cache key: the input files' content, not
// their paths, decides the network.
struct NetworkCommand {
  std::vector<std::string> args;
  std::vector<std::string> key_parts;
};

// The netconvert or netgenerate command that builds the network, before any rotation.
NetworkCommand NetworkCommandOf(const Scenario& s, std::int64_t seed) {
  const NetworkConfig& n = s.network;
  NetworkCommand c;
  c.key_parts = {kGeneratorVersion, SumoVersion()};
  auto add_file = [&](const char* flag, const std::string& path) {
    if (path.empty()) return;
    const std::string resolved = ResolvePath(s, path);
    c.args.insert(c.args.end(), {flag, resolved});
    c.key_parts.insert(c.key_parts.end(), {flag, ReadFileOrThrow(resolved)});
  };
  if (n.kind == "file") {
    c.args = {"netconvert"};
    add_file("--sumo-net-file", n.file);
  } else if (n.kind == "plain") {
    c.args = {"netconvert"};
    add_file("--node-files", n.plain.nodes);
    add_file("--edge-files", n.plain.edges);
    add_file("--connection-files", n.plain.connections);
    add_file("--tllogic-files", n.plain.tllogics);
  } else {
    c.args = NetgenerateArgs(n, seed);
    c.key_parts.insert(c.key_parts.end(), c.args.begin(), c.args.end());
  }
  if (n.kind != "file") {
    // Sidewalks on every road: the LiDAR world raises them as curbs.
    const std::vector<std::string> common{"--sidewalks.guess", "true",
                                          "--no-turnarounds.except-deadend", "true"};
    c.args.insert(c.args.end(), common.begin(), common.end());
    c.key_parts.insert(c.key_parts.end(), common.begin(), common.end());
  }
  return c;
}

// Runs `args` into `tmp`; with `second_pass`, into a file of its own first, then turns that by
// `rotate` into `tmp`.
void RunNetworkCommand(const std::vector<std::string>& args, const std::vector<std::string>& rotate,
                       bool second_pass, const std::string& tmp, const std::string& what) {
  std::vector<std::string> run = args;
  const std::string first = second_pass ? tmp + ".unrotated.net.xml" : tmp;
  run.insert(run.end(), {"--output-file", first});
  RunOrThrow(run, what);
  if (!second_pass) return;
  std::vector<std::string> turn{"netconvert", "--sumo-net-file", first};
  turn.insert(turn.end(), rotate.begin(), rotate.end());
  turn.insert(turn.end(), {"--output-file", tmp});
  RunOrThrow(turn, what + " (rotating it)");
  std::filesystem::remove(first);
}

std::string BuildNetwork(const Scenario& s, std::int64_t seed, const std::string& cache_dir,
                         bool* cached) {
  const NetworkConfig& n = s.network;
  const bool rotated = n.rotation_deg != 0.0;
  if (n.kind == "file" && !rotated) {
    *cached = true;
    return ResolvePath(s, n.file);
  }
  NetworkCommand command = NetworkCommandOf(s, seed);
  // netconvert turns clockwise; netgenerate cannot turn, so its output is converted once more.
  const std::vector<std::string> rotate{"--proj.rotate", Num(-n.rotation_deg)};
  const bool second_pass = rotated && command.args.front() == "netgenerate";
  if (rotated) {
    if (!second_pass) command.args.insert(command.args.end(), rotate.begin(), rotate.end());
    command.key_parts.insert(command.key_parts.end(), rotate.begin(), rotate.end());
  }
  const std::string name = s.name + "-" + HashParts(command.key_parts) + ".net.xml";
  const std::string what = s.source_file + ": network.kind '" + n.kind + "': building the network";
  return CachedFile(
      cache_dir + "/networks", name,
      [&](const std::string& tmp) {
        RunNetworkCommand(command.args, rotate, second_pass, tmp, what);
      },
      cached);
}

// A .net.xml without the header comment SUMO's tools write (date, options, the temporary output
// path): two builds of one network give the same routes key.
std::string NetworkContent(const std::string& net_xml) {
  const std::size_t start = net_xml.find("<net ");
  return start == std::string::npos ? net_xml : net_xml.substr(start);
}

// The randomTrips.py command that draws the trips into `trips_file`.
std::vector<std::string> RandomTripsArgs(const DemandConfig& d, const std::string& net_file,
                                         const std::string& trips_file,
                                         const std::string& seed_text,
                                         const std::string& trip_attributes) {
  return {"python3",
          SumoToolsDir() + "/randomTrips.py",
          "--net-file",
          net_file,
          "--output-trip-file",
          trips_file,
          "--seed",
          seed_text,
          "--begin",
          "0",
          "--end",
          Num(d.end),
          "--period",
          Num(d.period),
          "--fringe-factor",
          Num(d.fringe_factor),
          "--min-distance",
          Num(d.min_distance),
          "--trip-attributes",
          trip_attributes};
}

// The duarouter command that routes the trips into `out`. It also writes every route's
// alternatives (1-7 MB, next to its output, by default): codiff never reads them.
std::vector<std::string> DuarouterArgs(const std::string& net_file, const std::string& trips_file,
                                       const std::string& types_file, const std::string& out,
                                       const std::string& seed_text) {
  return {"duarouter", "--net-file",
          net_file,    "--route-files",
          trips_file,  "--additional-files",
          types_file,  "--output-file",
          out,         "--seed",
          seed_text,   "--alternatives-output",
          "/dev/null", "--ignore-errors",
          "true",      "--no-step-log",
          "true",      "--no-warnings",
          "true",      "--write-license",
          "false"};
}

// Draws the trips and routes them into `tmp`, through temporary files removed either way.
void WriteRoutes(const Scenario& s, const std::string& net_file, const std::string& types,
                 const std::string& seed_text, const std::string& trip_attributes,
                 const std::string& tmp) {
  if (s.demand.period == 0) {  // no random trips: a scene's own vehicles only (sim/typology.h)
    WriteFileAtomically(tmp, "<routes>\n" +
                                 types.substr(types.find('\n') + 1,
                                              types.rfind("</additional>") - types.find('\n') - 1) +
                                 "</routes>\n");
    return;
  }
  const std::string types_file = tmp + ".vtypes.add.xml";
  const std::string trips_file = tmp + ".trips.xml";
  const RegisteredTemporary types_registered(types_file);
  const RegisteredTemporary trips_registered(trips_file);
  WriteFileAtomically(types_file, types);
  const std::string what = s.source_file + ": demand: ";
  try {
    RunOrThrow(RandomTripsArgs(s.demand, net_file, trips_file, seed_text, trip_attributes),
               what + "randomTrips");
    RunOrThrow(DuarouterArgs(net_file, trips_file, types_file, tmp, seed_text), what + "duarouter");
  } catch (...) {
    std::remove(types_file.c_str());
    std::remove(trips_file.c_str());
    throw;
  }
  std::remove(types_file.c_str());
  std::remove(trips_file.c_str());
}

std::string BuildRoutes(const Scenario& s, const std::string& net_file, std::int64_t seed,
                        const std::string& cache_dir, bool* cached) {
  const DemandConfig& d = s.demand;
  const std::string types = VehicleTypesXml(d.mix);
  const std::string seed_text = std::to_string(seed);
  // Insert on the best lane at the highest safe speed: with SUMO's defaults (first lane, standing
  // start) insertion, not the road, limits how dense traffic can get.
  const std::string trip_attributes = "type=\"mix\" departLane=\"best\" departSpeed=\"max\"";
  const std::vector<std::string> key_parts{kGeneratorVersion,
                                           SumoVersion(),
                                           NetworkContent(ReadFileOrThrow(net_file)),
                                           types,
                                           trip_attributes,
                                           seed_text,
                                           Num(d.period),
                                           Num(d.end),
                                           Num(d.fringe_factor),
                                           Num(d.min_distance)};
  const std::string name = s.name + "-" + HashParts(key_parts) + ".rou.xml";
  return CachedFile(
      cache_dir + "/routes", name,
      [&](const std::string& tmp) {
        WriteRoutes(s, net_file, types, seed_text, trip_attributes, tmp);
      },
      cached);
}

}  // namespace

std::string VehicleTypesXml(const VehicleMix& mix) {
  struct Share {
    const char* id;
    const char* vclass;
    double share;
  };
  const Share shares[] = {{"car", "passenger", mix.passenger},
                          {"van", "delivery", mix.van},
                          {"truck", "truck", mix.truck},
                          {"bus", "bus", mix.bus},
                          {"motorcycle", "motorcycle", mix.motorcycle},
                          {"bicycle", "bicycle", mix.bicycle}};
  std::ostringstream xml;
  xml << "<additional>\n  <vTypeDistribution id=\"mix\">\n";
  for (const Share& s : shares) {
    if (s.share <= 0) continue;
    // Dimensions, speeds and car-following parameters are SUMO's defaults for the vClass.
    xml << "    <vType id=\"" << s.id << "\" vClass=\"" << s.vclass << "\" probability=\""
        << Num(s.share) << "\"/>\n";
  }
  xml << "  </vTypeDistribution>\n</additional>\n";
  return xml.str();
}

std::int64_t DeriveSeed(std::int64_t seed, const std::string& purpose) {
  std::uint64_t z = static_cast<std::uint64_t>(seed) ^ Fnv1a(purpose);
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  z ^= z >> 31;
  return static_cast<std::int64_t>(z & 0x7fffffffULL);
}

SumoInputs PrepareSumoInputs(const Scenario& scenario, std::int64_t seed,
                             const std::string& cache_dir) {
  SumoToolsDir();
  SumoInputs inputs;
  inputs.net_file =
      BuildNetwork(scenario, DeriveSeed(seed, "network"), cache_dir, &inputs.network_from_cache);
  inputs.route_file = BuildRoutes(scenario, inputs.net_file, DeriveSeed(seed, "demand"), cache_dir,
                                  &inputs.routes_from_cache);
  return inputs;
}

std::vector<std::string> SumoArguments(const Scenario& scenario, const SumoInputs& inputs,
                                       std::int64_t seed) {
  std::vector<std::string> arguments{"--net-file",
                                     inputs.net_file,
                                     "--route-files",
                                     inputs.route_file,
                                     "--step-length",
                                     Num(scenario.sumo.step),
                                     "--seed",
                                     std::to_string(DeriveSeed(seed, "sumo")),
                                     "--time-to-teleport",
                                     Num(scenario.sumo.time_to_teleport),
                                     "--no-step-log",
                                     "true",
                                     "--no-warnings",
                                     "true",
                                     "--duration-log.disable",
                                     "true",
                                     "--collision.action",
                                     "warn"};
  if (scenario.drive.enabled()) {
    // A closed-loop scene counts contact only (SUMO's default counts a gap below minGap), at
    // junctions too (SUMO checks priority, right-before-left and all-way-stop junctions there,
    // not unregulated ones).
    arguments.insert(arguments.end(),
                     {"--collision.mingap-factor", "0", "--collision.check-junctions", "true"});
  }
  if (scenario.drive.typology == "pull_out") {
    // The pull-out is a gradual move across (elsewhere SUMO's lane changes are one step).
    const PullOutConfig c = scenario.drive.pull_out.value_or(PullOutConfig{});
    arguments.insert(arguments.end(), {"--lanechange.duration", Num(c.lane_change)});
  }
  return arguments;
}

}  // namespace codiff::sim
