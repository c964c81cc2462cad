#pragma once
// A scenario: the road network, the traffic demand, the SUMO session and the connected agents of
// one run. Loaded strictly from YAML (see config_io.h); every default is the in-class initialiser
// below. Relative paths in a scenario file are resolved against the file's folder.

#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "sim/attacker.h"
#include "sim/base/config_io.h"

namespace codiff::sim {

/// netgenerate --grid: x_number × y_number junctions, blocks of x_length × y_length metres.
struct GridNetwork {
  int x_number = 4;
  int y_number = 4;
  double x_length = 120.0;
  double y_length = 120.0;
  double attach_length = 0.0;  ///< fringe edges attached to the outer junctions (0 = none)
  template <class A>
  void Serialize(A* a) {
    a->Visit("x_number", &x_number);
    a->Visit("y_number", &y_number);
    a->Visit("x_length", &x_length);
    a->Visit("y_length", &y_length);
    a->Visit("attach_length", &attach_length);
  }
};

/// netgenerate --spider: radial arms crossed by concentric circles.
struct SpiderNetwork {
  int arms = 6;
  int circles = 3;
  double space_radius = 100.0;
  bool omit_center = false;
  template <class A>
  void Serialize(A* a) {
    a->Visit("arms", &arms);
    a->Visit("circles", &circles);
    a->Visit("space_radius", &space_radius);
    a->Visit("omit_center", &omit_center);
  }
};

/// netgenerate --rand: a random planar network (seeded from the scenario seed).
struct RandomNetwork {
  int iterations = 50;
  double bidi_probability = 1.0;
  double min_distance = 80.0;
  double max_distance = 200.0;
  template <class A>
  void Serialize(A* a) {
    a->Visit("iterations", &iterations);
    a->Visit("bidi_probability", &bidi_probability);
    a->Visit("min_distance", &min_distance);
    a->Visit("max_distance", &max_distance);
  }
};

/// netconvert over hand-written plain XML files (connections and traffic-light logics optional).
struct PlainNetwork {
  std::string nodes;
  std::string edges;
  std::string connections;
  std::string tllogics;
  template <class A>
  void Serialize(A* a) {
    a->Visit("nodes", &nodes);
    a->Visit("edges", &edges);
    a->Visit("connections", &connections);
    a->Visit("tllogics", &tllogics);
  }
};

struct NetworkConfig {
  std::string kind;  ///< grid | spider | random | plain | file
  std::string file;  ///< a user's .net.xml (kind: file)
  GridNetwork grid;
  SpiderNetwork spider;
  RandomNetwork random;
  PlainNetwork plain;
  int lanes = 2;               ///< lanes per direction on generated edges
  double speed_limit = 13.89;  ///< m/s on generated edges (50 km/h)
  bool traffic_lights = true;  ///< signalise generated junctions
  /// Degrees counter-clockwise about the network's origin, applied to any kind after it is built
  /// (SUMO's netconvert --proj.rotate): a grid whose roads run at any angle.
  double rotation_deg = 0.0;
  template <class A>
  void Serialize(A* a) {
    a->Visit("kind", &kind, config::Presence::kRequired);
    a->Visit("file", &file);
    a->Visit("grid", &grid);
    a->Visit("spider", &spider);
    a->Visit("random", &random);
    a->Visit("plain", &plain);
    a->Visit("lanes", &lanes);
    a->Visit("speed_limit", &speed_limit);
    a->Visit("traffic_lights", &traffic_lights);
    a->Visit("rotation_deg", &rotation_deg);
  }
};

/// Shares of each SUMO vehicle class in the demand (normalised; dimensions are SUMO's vClass
/// defaults).
struct VehicleMix {
  double passenger = 0.82;
  double van = 0.07;  ///< SUMO vClass "delivery"
  double truck = 0.04;
  double bus = 0.02;
  double motorcycle = 0.05;
  double bicycle = 0.0;
  template <class A>
  void Serialize(A* a) {
    a->Visit("passenger", &passenger);
    a->Visit("van", &van);
    a->Visit("truck", &truck);
    a->Visit("bus", &bus);
    a->Visit("motorcycle", &motorcycle);
    a->Visit("bicycle", &bicycle);
  }
};

/// Longest accepted demand.warmup, s. An hour of simulated traffic fills any network a scenario
/// describes (the shipped ones need 90–150 s); SUMO steps a dense network at roughly 1000 steps
/// per second, so an hour at 0.1 s steps already takes about a minute, and anything much longer
/// is a typo (1e9 s would run for months) rather than a warm-up.
constexpr double kMaxWarmupSeconds = 3600.0;

/// Random trips (randomTrips.py) routed by duarouter.
struct DemandConfig {
  double period = 1.0;  ///< s between departures (randomTrips --period); < 1 for dense; 0: none
  double end = 3600.0;  ///< s, last departure
  double fringe_factor = 10.0;  ///< trips start/end on the fringe this much more often
  double min_distance = 300.0;  ///< m, shortest straight-line trip
  double warmup = 60.0;         ///< s simulated before the first recorded tick, 0..3600
  VehicleMix mix;
  template <class A>
  void Serialize(A* a) {
    a->Visit("period", &period);
    a->Visit("end", &end);
    a->Visit("fringe_factor", &fringe_factor);
    a->Visit("min_distance", &min_distance);
    a->Visit("warmup", &warmup);
    a->Visit("mix", &mix);
  }
};

struct SumoConfig {
  std::string backend = "libsumo";  ///< libsumo (in-process) | traci (external server)
  std::string host = "127.0.0.1";   ///< traci: server address
  int port = 0;                     ///< traci: server port; 0 = start our own sumo on a free port
  double timeout = 60.0;            ///< traci: s to wait for each answer of a server at `port`
  double step = 0.1;                ///< s per tick
  double time_to_teleport = 300.0;  ///< s a vehicle may stay jammed before SUMO teleports it
  template <class A>
  void Serialize(A* a) {
    a->Visit("backend", &backend);
    a->Visit("host", &host);
    a->Visit("port", &port);
    a->Visit("timeout", &timeout);
    a->Visit("step", &step);
    a->Visit("time_to_teleport", &time_to_teleport);
  }
};

/// LiDAR mount in the vehicle frame: x forward, y left from the box centre, z above the ground.
struct MountConfig {
  double x = 0.0;
  double y = 0.0;
  double z = 1.9;
  template <class A>
  void Serialize(A* a) {
    a->Visit("x", &x);
    a->Visit("y", &y);
    a->Visit("z", &z);
  }
};

struct AgentsConfig {
  int connected_vehicles = 3;
  std::vector<std::string> classes{"car"};  ///< actor classes eligible as connected vehicles
  /// cluster: agent 0 at random, the others its nearest eligible vehicles; random: all at random.
  std::string selection = "cluster";
  /// on_leave: a slot is refilled when its vehicle leaves the network;
  /// out_of_range: also when it drifts beyond comm_range of agent 0 (the ego).
  std::string replacement = "on_leave";
  double comm_range = 70.0;  ///< m
  MountConfig mount;
  /// SUMO ids of the connected vehicles, slot by slot (the ego first), instead of a draw: a
  /// scene's named vehicles (drive.typology). As many as connected_vehicles; never replaced.
  std::vector<std::string> ids;
  template <class A>
  void Serialize(A* a) {
    a->Visit("connected_vehicles", &connected_vehicles);
    a->Visit("ids", &ids);
    a->Visit("classes", &classes);
    a->Visit("selection", &selection);
    a->Visit("replacement", &replacement);
    a->Visit("comm_range", &comm_range);
    a->Visit("mount", &mount);
  }
};

/// A roadside unit beside a junction of the network.
struct RsuConfig {
  std::string junction;                ///< SUMO junction id
  std::vector<double> offset{0., 0.};  ///< m, [east, north] from the junction centre
  double mast_height = 5.5;            ///< m, LiDAR above the ground
  bool face_junction = true;           ///< look at the junction centre; else use heading
  double heading = 0.0;                ///< degrees, math convention (0 = east, counter-clockwise)
  template <class A>
  void Serialize(A* a) {
    a->Visit("junction", &junction, config::Presence::kRequired);
    a->Visit("offset", &offset);
    a->Visit("mast_height", &mast_height);
    a->Visit("face_junction", &face_junction);
    a->Visit("heading", &heading);
  }
};

/// One LiDAR: a catalogue model (see lidar/sensor_model.h) with optional overrides; 0 or -1
/// keeps the model's own value. "generic" builds the beam table from channels and FOV, or takes
/// an explicit table of elevations.
struct SensorConfig {
  std::string model = "hdl64";     ///< vlp16 | hdl32 | hdl64 | vls128 | os1-64 | os1-128 | generic
  int columns = 0;                 ///< firings per revolution (0 = the model's)
  double rate = 0.0;               ///< Hz (0 = the model's, 10)
  double min_range = 0.0;          ///< m (0 = the model's)
  double max_range = 0.0;          ///< m, for the spec target (0 = the model's)
  double range_noise = -1.0;       ///< m, 1 sigma (-1 = the model's)
  int channels = 32;               ///< generic: number of beams, spread over [fov_down, fov_up]
  double fov_up = 10.0;            ///< generic: degrees
  double fov_down = -30.0;         ///< generic: degrees
  std::vector<double> elevations;  ///< generic: explicit table, degrees, low -> high

  /// The catalogue model `name` with no overrides.
  static SensorConfig Of(const std::string& name) {
    SensorConfig config;
    config.model = name;
    return config;
  }
  template <class A>
  void Serialize(A* a) {
    a->Visit("model", &model);
    a->Visit("columns", &columns);
    a->Visit("rate", &rate);
    a->Visit("min_range", &min_range);
    a->Visit("max_range", &max_range);
    a->Visit("range_noise", &range_noise);
    a->Visit("channels", &channels);
    a->Visit("fov_up", &fov_up);
    a->Visit("fov_down", &fov_down);
    a->Visit("elevations", &elevations);
  }
};

/// What happens to a beam between the sensor and the surface and back.
struct LidarPhysics {
  double random_dropoff = 0.0;     ///< probability that any return is lost
  bool intensity_dropoff = true;   ///< returns too weak for the detector (laser radar eq.) are lost
  bool motion_distortion = false;  ///< fire each column at its own time in the sweep
  std::string weather = "clear";   ///< clear | fog | rain
  double attenuation = -1.0;       ///< 1/m, alpha in exp(-2 alpha R) (-1: clear 0, rain 0.01,
                                   ///< fog 0.06)
  double backscatter = -1.0;       ///< probability per beam of a false droplet return (-1: clear 0,
                                   ///< rain 0.01, fog 0.2)
  template <class A>
  void Serialize(A* a) {
    a->Visit("random_dropoff", &random_dropoff);
    a->Visit("intensity_dropoff", &intensity_dropoff);
    a->Visit("motion_distortion", &motion_distortion);
    a->Visit("weather", &weather);
    a->Visit("attenuation", &attenuation);
    a->Visit("backscatter", &backscatter);
  }
};

/// The static world around the roads (buildings and furniture are placed from the seed).
struct WorldConfig {
  bool buildings = true;  ///< random lots (a network's own building polygons are always built)
  bool furniture = true;  ///< street lamps, trees, signs
  double building_setback = 3.0;  ///< m of free space between a building and any lane edge
  double lot_size = 20.0;         ///< m, typical building footprint side
  double min_height = 6.0;        ///< m
  double max_height = 30.0;       ///< m
  template <class A>
  void Serialize(A* a) {
    a->Visit("buildings", &buildings);
    a->Visit("furniture", &furniture);
    a->Visit("building_setback", &building_setback);
    a->Visit("lot_size", &lot_size);
    a->Visit("min_height", &min_height);
    a->Visit("max_height", &max_height);
  }
};

struct LidarConfig {
  SensorConfig vehicle;                           ///< on every connected vehicle's roof
  SensorConfig rsu = SensorConfig::Of("vls128");  ///< on every RSU mast
  LidarPhysics physics;
  WorldConfig world;
  template <class A>
  void Serialize(A* a) {
    a->Visit("vehicle", &vehicle);
    a->Visit("rsu", &rsu);
    a->Visit("physics", &physics);
    a->Visit("world", &world);
  }
};

/// What the communication channel does to messages between agents (sim/channel.h). Applied when
/// data is consumed, never baked into datasets.
struct ChannelConfig {
  std::string noise = "gaussian";  ///< gaussian | laplace (sigma_* is then the Laplace scale b)
  /// per_frame: a fresh draw per agent per frame, the ego included (CoAlign / HEAL);
  /// fixed_bias: one draw per non-ego agent for the whole run (OpenCOOD / V2X-ViT, also on z).
  std::string mode = "per_frame";
  double sigma_t = 0.0;        ///< m, on x and y
  double sigma_r = 0.0;        ///< degrees, on yaw
  std::string delay = "none";  ///< none | fixed | uniform | binomial
  double delay_ms = 0.0;       ///< fixed: the delay; uniform: the upper bound
  int binomial_n = 10;         ///< binomial: frames ~ B(n, p) (CoBEVFlow)
  double binomial_p = 0.3;
  double loss = 0.0;   ///< probability that a message is lost
  double range = 0.0;  ///< m, communication range (0 = unlimited)
  /// Mbit/s of each sender -> receiver link (0 = no link model: a message takes no time to
  /// send). With a link a message of B bits takes B / link_mbps µs on the air after the
  /// delay above, and the sender sends one message at a time (sim/channel.h).
  double link_mbps = 0.0;
  /// What link_mbps may be, and its words for errors (a scenario's and a sweep variant's).
  static bool ValidLinkMbps(double mbps) { return std::isfinite(mbps) && mbps >= 0; }
  static constexpr const char* kLinkMbpsExpected = "a finite Mbit/s >= 0 (0: no link model)";
  std::int64_t seed = 303;  ///< the noise stream (CoAlign's test seed by default)
  /// Faulty and adversarial agents (sim/attacker.h: kinds, strengths, defaults); none by default.
  std::vector<AttackerConfig> attackers;
  template <class A>
  void Serialize(A* a) {
    a->Visit("noise", &noise);
    a->Visit("mode", &mode);
    a->Visit("sigma_t", &sigma_t);
    a->Visit("sigma_r", &sigma_r);
    a->Visit("delay", &delay);
    a->Visit("delay_ms", &delay_ms);
    a->Visit("binomial_n", &binomial_n);
    a->Visit("binomial_p", &binomial_p);
    a->Visit("loss", &loss);
    a->Visit("range", &range);
    a->Visit("link_mbps", &link_mbps);
    a->Visit("seed", &seed);
    a->Visit("attackers", &attackers);
  }
};

/// Which actors count as ground truth for an ego frame (pipeline/ground_truth.h).
struct EvaluationConfig {
  /// [x_min, y_min, z_min, x_max, y_max, z_max] in the ego's LiDAR frame; a box counts only if
  /// all 8 corners are inside in x and y (OpenCOOD's rule). Default: OPV2V's range.
  std::vector<double> range{-140.8, -40.0, -3.0, 140.8, 40.0, 1.0};
  int min_points = 1;  ///< visible: at least this many points from one agent in range
  template <class A>
  void Serialize(A* a) {
    a->Visit("range", &range);
    a->Visit("min_points", &min_points);
  }
};

/// A closed-loop scene's timing and speeds (sim/typology.h). A two-number list [low, high] is
/// drawn uniformly per seed; give both equal for a fixed value.
///
/// stopped_lead (NHTSA pre-crash typology "lead vehicle stopped"): the ego follows a truck on a
/// two-lane road; a car stands in their lane ahead; the truck, which hides it, changes lanes
/// at the last moment.
struct StoppedLeadConfig {
  std::vector<double> speed{22.0, 26.0};  ///< m/s of the ego and the truck at the start
  std::vector<double> headway{0.6, 1.0};  ///< s: the ego's gap to the truck, over its speed
  std::vector<double> cut_out{0.4, 0.9};  ///< s: the truck's time to the car when it changes
  double lead_distance = 160.0;           ///< m from the ego's start to the stopped car
  template <class A>
  void Serialize(A* a) {
    a->Visit("speed", &speed);
    a->Visit("headway", &headway);
    a->Visit("cut_out", &cut_out);
    a->Visit("lead_distance", &lead_distance);
  }
};

/// The timing of a junction encounter, drawn per seed: the ego and a foe drive at constant speed
/// to their stop lines, the foe arriving arrival_gap s after the ego.
struct EncounterConfig {
  std::vector<double> ego_speed{12.0, 15.0};   ///< m/s
  std::vector<double> foe_speed{11.0, 14.0};   ///< m/s
  std::vector<double> arrival_gap{-0.6, 0.6};  ///< s the foe reaches its stop line after the ego
  double ego_distance = 70.0;                  ///< m from the ego's front to its stop line
  template <class A>
  void Serialize(A* a) {
    a->Visit("ego_speed", &ego_speed);
    a->Visit("foe_speed", &foe_speed);
    a->Visit("arrival_gap", &arrival_gap);
    a->Visit("ego_distance", &ego_distance);
  }
};

/// crossing (NHTSA "straight crossing paths"): the ego crosses an unsignalised junction on the
/// major road while a foe on the minor road, hidden by corner buildings, does not yield.
struct CrossingConfig : EncounterConfig {
  double building_setback = 7.0;  ///< m from each road's axis to the corner buildings (0: none)
  template <class A>
  void Serialize(A* a) {
    EncounterConfig::Serialize(a);
    a->Visit("building_setback", &building_setback);
  }
};

/// left_turn (NHTSA "left turn across path, opposite direction"): the ego turns left at an
/// unsignalised junction across the oncoming through lane, where a foe comes on hidden behind an
/// oncoming truck that waits in the turn lane beside it.
struct LeftTurnConfig : EncounterConfig {
  LeftTurnConfig() {
    ego_speed = {8.0, 10.0};  // turning speeds
    arrival_gap = {0.0, 1.0};
    ego_distance = 60.0;
  }
};

/// pull_out (NHTSA "vehicle(s) parking, same direction"): a car leaves a row of parked trucks
/// into the ego's lane as the ego comes by; the trucks hide it until it is half out.
struct PullOutConfig {
  std::vector<double> ego_speed{11.0, 14.0};    ///< m/s
  std::vector<double> time_to_reach{1.2, 2.0};  ///< s: the ego's time to the car as it starts
  std::vector<double> puller_speed{3.0, 5.0};   ///< m/s the car pulls out towards
  double lane_change = 2.0;  ///< s its move to the ego's lane takes (SUMO's lanechange.duration)
  int parked = 6;            ///< trucks in the row, half of them behind the car
  double puller_distance = 120.0;  ///< m from the ego's start to the car's front
  template <class A>
  void Serialize(A* a) {
    a->Visit("ego_speed", &ego_speed);
    a->Visit("time_to_reach", &time_to_reach);
    a->Visit("puller_speed", &puller_speed);
    a->Visit("lane_change", &lane_change);
    a->Visit("parked", &parked);
    a->Visit("puller_distance", &puller_distance);
  }
};

/// The closed loop (codiff drive): a pre-crash typology's scripted vehicles. The planner drives
/// "ego" and, with `followers`, the connected cars "follower_1".. behind it on its route; they
/// and the scene's other named vehicles are agents.ids.
struct DriveConfig {
  /// "" (none) | stopped_lead | crossing | left_turn | pull_out
  std::string typology;
  std::optional<StoppedLeadConfig> stopped_lead;  ///< its settings (unset: the defaults)
  std::optional<CrossingConfig> crossing;
  std::optional<LeftTurnConfig> left_turn;
  std::optional<PullOutConfig> pull_out;
  /// Connected cars behind the ego in its lane, at its speed, each driven by its own planner on
  /// what the same perception source gives it as the receiving agent: 0..3.
  int followers = 0;
  double follower_headway = 1.0;  ///< s from a follower's front to the rear of the car ahead
  bool enabled() const { return !typology.empty(); }
  template <class A>
  void Serialize(A* a) {
    a->Visit("typology", &typology, config::Presence::kRequired);
    a->Visit("stopped_lead", &stopped_lead);
    a->Visit("crossing", &crossing);
    a->Visit("left_turn", &left_turn);
    a->Visit("pull_out", &pull_out);
    a->Visit("followers", &followers);
    a->Visit("follower_headway", &follower_headway);
  }
};

/// The vehicles the planner drives: "ego", then "follower_1".."follower_K".
std::vector<std::string> ControlledVehicles(const DriveConfig& drive);

struct Scenario {
  std::string name;
  std::int64_t random_seed = 1;
  int frames = 300;  ///< ticks recorded after the warm-up
  NetworkConfig network;
  DemandConfig demand;
  SumoConfig sumo;
  AgentsConfig agents;
  std::vector<RsuConfig> rsus;
  LidarConfig lidar;
  ChannelConfig channel;
  EvaluationConfig evaluation;
  DriveConfig drive;  ///< empty typology: no closed-loop scene

  std::string source_file;  ///< where it was loaded from (not serialised)
  std::string base_dir;     ///< folder relative paths resolve against (not serialised)

  template <class A>
  void Serialize(A* a) {
    a->Visit("name", &name, config::Presence::kRequired);
    a->Visit("random_seed", &random_seed);
    a->Visit("frames", &frames);
    a->Visit("network", &network, config::Presence::kRequired);
    a->Visit("demand", &demand);
    a->Visit("sumo", &sumo);
    a->Visit("agents", &agents);
    a->Visit("rsus", &rsus);
    a->Visit("lidar", &lidar);
    a->Visit("channel", &channel);
    a->Visit("evaluation", &evaluation);
    a->Visit("drive", &drive);
  }
};

/// Loads and validates a scenario file.
/// @throws codiff::Error naming the file, line and field on any problem.
Scenario LoadScenario(const std::string& path);

/// Parses and validates scenario YAML text; `file` names it in messages, `base_dir` resolves paths.
Scenario ParseScenario(const std::string& yaml_text, const std::string& file,
                       const std::string& base_dir);

/// `scenario` with the settings of `yaml_text` (a partial scenario: `frames: 20`, `demand:
/// {vehicles: 40}`) read over it, then validated; keys it leaves out keep their values, lists it
/// names are replaced whole. `source` names the text in messages ("overrides").
/// @throws codiff::Error naming `source` and the field (an unknown key is an error), or the
/// scenario's file for a combination that fails validation.
Scenario OverlayScenario(const Scenario& scenario, const std::string& yaml_text,
                         const std::string& source);

/// Checks ranges and cross-field rules. @throws codiff::Error naming the file and field.
void Validate(const Scenario& scenario);

/// Checks a channel config on its own (CLI overrides are checked again). @throws codiff::Error.
void ValidateChannel(const ChannelConfig& channel, const std::string& file);

/// The effective scenario as YAML, written next to every output.
std::string ToYaml(const Scenario& scenario);

/// Resolves a path from the scenario against its folder (absolute paths pass through).
std::string ResolvePath(const Scenario& scenario, const std::string& path);

}  // namespace codiff::sim
