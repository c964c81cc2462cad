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

double Draw(const std::vector<double>& span, Rng* rng) {
  return span[0] + (span[1] - span[0]) * rng->Uniform();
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
                  s.drive.typology == "crossing" ? "crossing" : "straight", ".*.xml)");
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
                  " (the scene needs its own network: "
                  "scenarios/networks/",
                  s.drive.typology == "crossing" ? "crossing" : "straight", ".*.xml)");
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
    constexpr double kStart = 30.0;  // the ego's front, m along the road
    const double truck_front = kStart + headway_ * speed_ + kTruckLength;
    const double lead_front = kStart + lead_distance_;
    if (lead_front > length - 10 || truck_front + 20 > lead_front - kCarLength) {
      throw MakeError(scenario_.source_file,
                      ": 'drive.stopped_lead.lead_distance': the stopped car at ", lead_distance_,
                      " m does not fit between the truck (its front at ", truck_front,
                      " m) and the road's end (", length, " m)");
    }
    session->AddVehicle(Car("ego", {"AB"}, right, kStart, speed_));
    ScriptedVehicle truck = Car("truck", {"AB"}, right, truck_front, speed_);
    truck.vclass = "truck";
    truck.length = kTruckLength, truck.width = kTruckWidth, truck.height = kTruckHeight;
    session->AddVehicle(truck);
    session->AddVehicle(Car("lead", {"AB"}, right, lead_front, 0.0));
    ControlledByPlanner(session, "ego");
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

class Crossing final : public Typology {
 public:
  Crossing(const Scenario& s, std::int64_t seed) : scenario_(s) {
    config_ = s.drive.crossing.value_or(CrossingConfig{});
    Rng rng(static_cast<std::uint64_t>(DeriveSeed(seed, "typology")));
    ego_speed_ = Draw(config_.ego_speed, &rng);
    foe_speed_ = Draw(config_.foe_speed, &rng);
    gap_ = Draw(config_.arrival_gap, &rng);
    drawn_ = {{"ego_speed", ego_speed_}, {"foe_speed", foe_speed_}, {"arrival_gap", gap_}};
  }

  void Setup(SumoSession* session, RoadGeometry* roads) override {
    const auto [ego_index, ego_lane] = VehicleLane(scenario_, *roads, "WC", 0);
    const auto [foe_index, foe_lane] = VehicleLane(scenario_, *roads, "SC", 0);
    // Both drive to their stop lines at constant speed: the foe's distance to its own is what it
    // covers while the ego reaches its line, plus the gap.
    const double foe_distance = foe_speed_ * (config_.ego_distance / ego_speed_ + gap_);
    if (foe_distance < 1 || foe_distance > foe_lane - 5 || config_.ego_distance > ego_lane - 5) {
      throw MakeError(scenario_.source_file, ": 'drive.crossing': the foe would start ",
                      foe_distance, " m before its stop line, outside its ", foe_lane,
                      " m arm (ego_distance, ego_speed, foe_speed, arrival_gap)");
    }
    session->AddVehicle(
        Car("ego", {"WC", "CE"}, ego_index, ego_lane - config_.ego_distance, ego_speed_));
    session->AddVehicle(Car("foe", {"SC", "CN"}, foe_index, foe_lane - foe_distance, foe_speed_));
    ControlledByPlanner(session, "ego");
    Blind(session, "foe", foe_speed_);
    if (config_.building_setback > 0) AddCornerBuildings(*roads, roads);
  }

  void BeforeStep(SumoSession*, const WorldState&) override {}

  std::vector<std::string> Conflicting() const override { return {"foe"}; }
  double GoalDistance() const override { return config_.ego_distance + 40.0; }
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
    const double a = config_.building_setback, b = a + 40.0;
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

  Scenario scenario_;
  CrossingConfig config_;
  double ego_speed_ = 0, foe_speed_ = 0, gap_ = 0;
};

}  // namespace

std::unique_ptr<Typology> MakeTypology(const Scenario& scenario, std::int64_t seed) {
  const std::string& name = scenario.drive.typology;
  if (name.empty()) return nullptr;
  if (name == "stopped_lead") return std::make_unique<StoppedLead>(scenario, seed);
  if (name == "crossing") return std::make_unique<Crossing>(scenario, seed);
  throw MakeError(scenario.source_file, ": 'drive.typology': no typology '", name, "'");
}

double InitialEgoSpeed(const Typology& typology) {
  for (const auto& [name, value] : typology.drawn()) {
    if (name == "ego_speed") return value;
  }
  return 0.0;
}

}  // namespace codiff::sim
