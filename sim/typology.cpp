#include "sim/typology.h"

#include <algorithm>
#include <cmath>

#include "sim/base/error.h"
#include "sim/base/random.h"
#include "sim/sumo_inputs.h"

namespace codiff::sim {

namespace {

// SUMO's default passenger car and a rigid truck tall enough to hide a car behind it.
constexpr double kCarLength = 4.5, kCarWidth = 1.8, kCarHeight = 1.5;
constexpr double kTruckLength = 12.0, kTruckWidth = 2.5, kTruckHeight = 3.6;
// A box van, the parked row of pull_out: wider and taller than the car it hides.
constexpr double kVanLength = 7.0, kVanWidth = 2.4, kVanHeight = 3.0;

double Draw(const std::vector<double>& span, Rng* rng) {
  return span[0] + (span[1] - span[0]) * rng->Uniform();
}

// The shipped network each typology is staged on.
std::string NetworkOf(const std::string& typology) {
  if (typology == "crossing" || typology == "left_turn") return typology;
  return "straight";
}

double LaneLength(const Scenario& s, const RoadGeometry& roads, const std::string& lane) {
  for (const LaneGeometry& l : roads.lanes) {
    if (l.id != lane) continue;
    double length = 0;
    for (std::size_t i = 1; i < l.centerline.size(); ++i) {
      length += (l.centerline[i] - l.centerline[i - 1]).norm();
    }
    return length;
  }
  throw MakeError(s.source_file, ": 'drive.typology' ", s.drive.typology,
                  ": the network has no lane '", lane,
                  "' (the scene needs its own network: scenarios/networks/",
                  NetworkOf(s.drive.typology), ".*.xml)");
}

// The SUMO index of the `k`-th lane for vehicles of `edge` (0 = rightmost; a guessed sidewalk
// holds SUMO's index 0), and its length. @throws codiff::Error when the network lacks it.
std::pair<int, double> VehicleLane(const Scenario& s, const RoadGeometry& roads,
                                   const std::string& edge, int k) {
  int seen = 0;
  for (int index = 0; index < 16; ++index) {
    const std::string id = edge + "_" + std::to_string(index);
    const auto lane = std::find_if(roads.lanes.begin(), roads.lanes.end(),
                                   [&id](const LaneGeometry& l) { return l.id == id; });
    if (lane == roads.lanes.end()) break;
    if (lane->sidewalk || seen++ < k) continue;
    return {index, LaneLength(s, roads, id)};
  }
  throw MakeError(s.source_file, ": 'drive.typology' ", s.drive.typology, ": edge '", edge,
                  "' has no vehicle lane ", k,
                  " (the scene needs its own network: scenarios/networks/",
                  NetworkOf(s.drive.typology), ".*.xml)");
}

ScriptedVehicle Truck(ScriptedVehicle v, double length, double width, double height) {
  v.vclass = "truck";
  v.length = length, v.width = width, v.height = height;
  return v;
}

ScriptedVehicle Car(const std::string& id, std::vector<std::string> edges, int lane,
                    double position, double speed) {
  ScriptedVehicle v;
  v.id = id;
  v.edges = std::move(edges);
  v.lane = lane;
  v.length = kCarLength, v.width = kCarWidth, v.height = kCarHeight;
  v.position = position;
  v.speed = speed;
  v.max_speed = std::max(speed, 1.0) * 1.5;
  return v;
}

// The ego under the planner: SUMO checks only acceleration and deceleration, and lets it brake
// up to its class's emergency deceleration.
void ControlledByPlanner(SumoSession* session, const std::string& id) {
  session->SetSpeedMode(id, SpeedMode::kPhysical);
  session->SetDeceleration(id, session->EmergencyDeceleration(id));
}

// The ego and its followers (drive.followers), each a car's length and follower_headway at the
// ego's speed behind the car ahead, on the ego's lane and route. @throws codiff::Error naming
// drive.followers when the last would start before the ego's first edge.
void AddEgo(const Scenario& s, const ScriptedVehicle& ego, SumoSession* session) {
  session->AddVehicle(ego);
  ScriptedVehicle v = ego;
  const std::vector<std::string> controlled = ControlledVehicles(s.drive);  // the ego first
  for (std::size_t k = 1; k < controlled.size(); ++k) {
    v.id = controlled[k];
    v.position -= kCarLength + s.drive.follower_headway * ego.speed;
    if (v.position < kCarLength) {
      throw MakeError(s.source_file, ": 'drive.followers': ", s.drive.followers,
                      " followers at follower_headway ", s.drive.follower_headway,
                      " s do not fit behind the ego, whose front starts ", ego.position,
                      " m into edge '", ego.edges.front(), "'");
    }
    session->AddVehicle(v);
  }
}

// The metres behind the ego's front its followers need at `speed` (the room AddEgo fills).
double FollowerRoom(const Scenario& s, double speed) {
  return s.drive.followers * (kCarLength + s.drive.follower_headway * speed);
}

// Every vehicle the planner drives (ControlledByPlanner).
void ControlledByPlanner(SumoSession* session, const Scenario& s) {
  for (const std::string& id : ControlledVehicles(s.drive)) ControlledByPlanner(session, id);
}

// A scripted vehicle that keeps `speed` whatever is in front of it.
void Blind(SumoSession* session, const std::string& id, double speed) {
  session->SetSpeedMode(id, SpeedMode::kPhysical);
  session->SetSpeed(id, speed);
}

class StoppedLead final : public Typology {
 public:
  StoppedLead(const Scenario& s, std::int64_t seed) : scenario_(s) {
    const StoppedLeadConfig c = s.drive.stopped_lead.value_or(StoppedLeadConfig{});
    Rng rng(static_cast<std::uint64_t>(DeriveSeed(seed, "typology")));
    speed_ = Draw(c.speed, &rng);
    headway_ = Draw(c.headway, &rng);
    cut_out_ = Draw(c.cut_out, &rng);
    lead_distance_ = c.lead_distance;
    drawn_ = {{"ego_speed", speed_}, {"headway", headway_}, {"cut_out", cut_out_}};
  }

  void Setup(SumoSession* session, RoadGeometry* roads) override {
    const auto [right, length] = VehicleLane(scenario_, *roads, "AB", 0);
    left_ = VehicleLane(scenario_, *roads, "AB", 1).first;
    const double kStart = 30.0 + FollowerRoom(scenario_, speed_);  // the ego's front, m
    const double truck_front = kStart + headway_ * speed_ + kTruckLength;
    const double lead_front = kStart + lead_distance_;
    if (lead_front > length - 10 || truck_front + 20 > lead_front - kCarLength) {
      throw MakeError(scenario_.source_file,
                      ": 'drive.stopped_lead.lead_distance': the stopped car at ", lead_distance_,
                      " m does not fit between the truck (its front at ", truck_front,
                      " m) and the road's end (", length, " m)");
    }
    AddEgo(scenario_, Car("ego", {"AB"}, right, kStart, speed_), session);
    session->AddVehicle(Truck(Car("truck", {"AB"}, right, truck_front, speed_), kTruckLength,
                              kTruckWidth, kTruckHeight));
    session->AddVehicle(Car("lead", {"AB"}, right, lead_front, 0.0));
    ControlledByPlanner(session, scenario_);
    Blind(session, "truck", speed_);
    Blind(session, "lead", 0.0);
  }

  void BeforeStep(SumoSession* session, const WorldState& world) override {
    const Actor* truck = world.FindActor("truck");
    const Actor* lead = world.FindActor("lead");
    if (changed_ || truck == nullptr || lead == nullptr) return;
    const double gap =
        (lead->center - truck->center).head<2>().norm() - 0.5 * (lead->size.x() + truck->size.x());
    if (gap > cut_out_ * std::max(truck->speed, 0.1)) return;
    session->ChangeLane("truck", left_, 1e6);  // and stays there
    changed_ = true;
  }

  std::vector<std::string> Conflicting() const override { return {"lead"}; }
  double GoalDistance() const override { return lead_distance_ - kCarLength - 2.0; }
  bool EndsAtGoal() const override { return false; }  // the goal is behind the car

 private:
  Scenario scenario_;
  double speed_ = 0, headway_ = 0, cut_out_ = 0, lead_distance_ = 0;
  int left_ = 1;  ///< SUMO's index of the lane the truck changes to
  bool changed_ = false;
};

// A junction encounter's draws (EncounterConfig) and where the foe starts.
class Encounter : public Typology {
 protected:
  Encounter(const Scenario& s, const EncounterConfig& c, std::int64_t seed) : scenario_(s) {
    Rng rng(static_cast<std::uint64_t>(DeriveSeed(seed, "typology")));
    ego_speed_ = Draw(c.ego_speed, &rng);
    foe_speed_ = Draw(c.foe_speed, &rng);
    gap_ = Draw(c.arrival_gap, &rng);
    ego_distance_ = c.ego_distance;
    drawn_ = {{"ego_speed", ego_speed_}, {"foe_speed", foe_speed_}, {"arrival_gap", gap_}};
  }

  // Both drive to their stop lines at constant speed: the foe's distance to its own is what it
  // covers while the ego reaches its line, plus the gap. @throws codiff::Error when either
  // start lies off its arm.
  double FoeDistance(double foe_lane, double ego_lane) const {
    const double foe_distance = foe_speed_ * (ego_distance_ / ego_speed_ + gap_);
    if (foe_distance < 1 || foe_distance > foe_lane - 5 || ego_distance_ > ego_lane - 5) {
      throw MakeError(scenario_.source_file, ": 'drive.", scenario_.drive.typology,
                      "': the foe would start ", foe_distance,
                      " m before its stop line, outside its ", foe_lane,
                      " m arm (ego_distance, ego_speed, foe_speed, arrival_gap)");
    }
    return foe_distance;
  }

  Scenario scenario_;
  double ego_speed_ = 0, foe_speed_ = 0, gap_ = 0, ego_distance_ = 0;
};

class Crossing final : public Encounter {
 public:
  Crossing(const Scenario& s, std::int64_t seed)
      : Encounter(s, s.drive.crossing.value_or(CrossingConfig{}), seed),
        building_setback_(s.drive.crossing.value_or(CrossingConfig{}).building_setback) {}

  void Setup(SumoSession* session, RoadGeometry* roads) override {
    const auto [ego_index, ego_lane] = VehicleLane(scenario_, *roads, "WC", 0);
    const auto [foe_index, foe_lane] = VehicleLane(scenario_, *roads, "SC", 0);
    const double foe_distance = FoeDistance(foe_lane, ego_lane);
    AddEgo(scenario_, Car("ego", {"WC", "CE"}, ego_index, ego_lane - ego_distance_, ego_speed_),
           session);
    session->AddVehicle(Car("foe", {"SC", "CN"}, foe_index, foe_lane - foe_distance, foe_speed_));
    ControlledByPlanner(session, scenario_);
    Blind(session, "foe", foe_speed_);
    if (building_setback_ > 0) AddCornerBuildings(*roads, roads);
  }

  void BeforeStep(SumoSession*, const WorldState&) override {}

  std::vector<std::string> Conflicting() const override { return {"foe"}; }
  double GoalDistance() const override { return ego_distance_ + 40.0; }
  bool EndsAtGoal() const override { return true; }

 private:
  // Four 40 m squares, one per quadrant, `building_setback` from both road axes.
  void AddCornerBuildings(const RoadGeometry& network, RoadGeometry* roads) const {
    const auto junction = std::find_if(network.junctions.begin(), network.junctions.end(),
                                       [](const JunctionGeometry& j) { return j.id == "C"; });
    if (junction == network.junctions.end()) {
      throw MakeError(scenario_.source_file,
                      ": 'drive.typology' crossing: the network has no junction 'C'");
    }
    const double a = building_setback_, b = a + 40.0;
    int k = 0;
    for (const double sx : {1.0, -1.0}) {
      for (const double sy : {1.0, -1.0}) {
        PolygonGeometry p;
        p.id = "corner_building_" + std::to_string(k++);
        p.type = "building";
        for (const auto& [x, y] : {std::pair{a, a}, {b, a}, {b, b}, {a, b}}) {
          p.outline.push_back(junction->center + Eigen::Vector2d(sx * x, sy * y));
        }
        roads->polygons.push_back(std::move(p));
      }
    }
  }

  double building_setback_ = 0;
};

class LeftTurn final : public Encounter {
 public:
  LeftTurn(const Scenario& s, std::int64_t seed)
      : Encounter(s, s.drive.left_turn.value_or(LeftTurnConfig{}), seed) {}

  // The ego turns W -> N; the truck waits in E's turn lane (to S) at its stop line; the foe comes
  // on in E's through lane beside it (to W) and reaches its stop line arrival_gap s after the
  // ego reaches its own.
  void Setup(SumoSession* session, RoadGeometry* roads) override {
    const auto [ego_index, ego_lane] = VehicleLane(scenario_, *roads, "WC", 0);
    const auto [through, through_length] = VehicleLane(scenario_, *roads, "EC", 0);
    const auto [turn, turn_length] = VehicleLane(scenario_, *roads, "EC", 1);
    const double foe_distance = FoeDistance(through_length, ego_lane);
    AddEgo(scenario_, Car("ego", {"WC", "CN"}, ego_index, ego_lane - ego_distance_, ego_speed_),
           session);
    session->AddVehicle(Truck(Car("truck", {"EC", "CS"}, turn, turn_length - 1.0, 0.0),
                              kTruckLength, kTruckWidth, kTruckHeight));
    session->AddVehicle(
        Car("foe", {"EC", "CW"}, through, through_length - foe_distance, foe_speed_));
    ControlledByPlanner(session, scenario_);
    Blind(session, "truck", 0.0);  // waiting for a gap that never comes
    Blind(session, "foe", foe_speed_);
  }

  void BeforeStep(SumoSession*, const WorldState&) override {}
  std::vector<std::string> Conflicting() const override { return {"foe"}; }
  double GoalDistance() const override { return ego_distance_ + 40.0; }
  bool EndsAtGoal() const override { return true; }
};

class PullOut final : public Typology {
 public:
  PullOut(const Scenario& s, std::int64_t seed) : scenario_(s) {
    config_ = s.drive.pull_out.value_or(PullOutConfig{});
    Rng rng(static_cast<std::uint64_t>(DeriveSeed(seed, "typology")));
    ego_speed_ = Draw(config_.ego_speed, &rng);
    time_to_reach_ = Draw(config_.time_to_reach, &rng);
    puller_speed_ = Draw(config_.puller_speed, &rng);
    drawn_ = {{"ego_speed", ego_speed_},
              {"time_to_reach", time_to_reach_},
              {"puller_speed", puller_speed_}};
  }

  // The ego drives in the left lane; the right lane is a row of parked vans with the car
  // ("puller") among them, half of the row behind it, a car's length of room ahead of it.
  void Setup(SumoSession* session, RoadGeometry* roads) override {
    const auto [right, length] = VehicleLane(scenario_, *roads, "AB", 0);
    left_ = VehicleLane(scenario_, *roads, "AB", 1).first;
    constexpr double kStart = 30.0, kGap = 1.5;  // the ego's front; the row's spacing, m
    const double puller_front = kStart + config_.puller_distance;
    const int behind = config_.parked / 2;
    const double row_end =
        puller_front + kCarLength + 2 * kGap + (config_.parked - behind) * (kVanLength + kGap);
    if (row_end > length - 10 ||
        puller_front - kCarLength - behind * (kVanLength + kGap) < kStart + 20) {
      throw MakeError(scenario_.source_file,
                      ": 'drive.pull_out': the parked row around the car at puller_distance ",
                      config_.puller_distance, " m does not fit between the ego's start and the ",
                      length, " m road's end (puller_distance, parked)");
    }
    AddEgo(scenario_, Car("ego", {"AB"}, left_, kStart, ego_speed_), session);
    session->AddVehicle(Car("puller", {"AB"}, right, puller_front, 0.0));
    for (int k = 0; k < config_.parked; ++k) {
      const double front = k < behind ? puller_front - kCarLength - kGap - k * (kVanLength + kGap)
                                      : puller_front + kCarLength + kGap +
                                            (k - behind + 1) * (kVanLength + kGap) - kGap;
      const std::string id = "parked_" + std::to_string(k);
      session->AddVehicle(
          Truck(Car(id, {"AB"}, right, front, 0.0), kVanLength, kVanWidth, kVanHeight));
      Blind(session, id, 0.0);
    }
    ControlledByPlanner(session, scenario_);
    Blind(session, "puller", 0.0);
  }

  // The car sets off and across once the ego is time_to_reach s from its rear.
  void BeforeStep(SumoSession* session, const WorldState& world) override {
    const Actor* ego = world.FindActor("ego");
    const Actor* puller = world.FindActor("puller");
    if (started_ || ego == nullptr || puller == nullptr) return;
    const double gap =
        (puller->center - ego->center).x() - 0.5 * (puller->size.x() + ego->size.x());
    if (gap > time_to_reach_ * std::max(ego->speed, 0.1)) return;
    session->SetSpeed("puller", puller_speed_);
    session->ChangeLane("puller", left_, 1e6);
    started_ = true;
  }

  std::vector<std::string> Conflicting() const override { return {"puller"}; }
  double GoalDistance() const override { return config_.puller_distance + 20.0; }
  bool EndsAtGoal() const override { return true; }

 private:
  Scenario scenario_;
  PullOutConfig config_;
  double ego_speed_ = 0, time_to_reach_ = 0, puller_speed_ = 0;
  int left_ = 1;
  bool started_ = false;
};

}  // namespace

std::unique_ptr<Typology> MakeTypology(const Scenario& scenario, std::int64_t seed) {
  const std::string& name = scenario.drive.typology;
  if (name.empty()) return nullptr;
  if (name == "stopped_lead") return std::make_unique<StoppedLead>(scenario, seed);
  if (name == "crossing") return std::make_unique<Crossing>(scenario, seed);
  if (name == "left_turn") return std::make_unique<LeftTurn>(scenario, seed);
  if (name == "pull_out") return std::make_unique<PullOut>(scenario, seed);
  throw MakeError(scenario.source_file, ": 'drive.typology': no typology '", name, "'");
}

double InitialEgoSpeed(const Typology& typology) {
  for (const auto& [name, value] : typology.drawn()) {
    if (name == "ego_speed") return value;
  }
  return 0.0;
}

}  // namespace codiff::sim
