#pragma once
// A closed-loop scene's scripted vehicles (scenario drive.typology; codiff drive): the NHTSA
// pre-crash typologies the testbed stages, each one where what decides the crash is seen by a
// partner or a roadside unit before the ego can see it. Each seed draws the scene's speeds and
// timing from the scenario's ranges.
//
//   stopped_lead  two-lane road (scenarios/networks/straight.*.xml, edge AB): "ego" follows
//                 "truck" in lane 0; "lead" stands in lane 0 ahead; the truck, driving blind at
//                 constant speed, changes to lane 1 when it is drive.stopped_lead.cut_out s from
//                 the lead's rear.
//   crossing      four-arm junction C of priority type (scenarios/networks/crossing.*.xml): "ego"
//                 on the major road W -> E, "foe" on the minor road S -> N timed to reach the
//                 junction drive.crossing.arrival_gap s after the ego would; four corner
//                 buildings hide each road from the other.
//   left_turn     the same junction with a left-turn lane on arm E (scenarios/networks/
//                 left_turn.*.xml): "ego" turns left W -> N; "truck" waits in E's turn lane at
//                 its stop line (to S, it never goes); "foe" comes on in E's through lane beside
//                 it (E -> W), timed to reach its stop line drive.left_turn.arrival_gap s after
//                 the ego reaches its own; the truck hides it from the ego.
//   pull_out      the two-lane road: "ego" in lane 1; lane 0 a row of drive.pull_out.parked vans
//                 ("parked_K") with a car ("puller") among them; when the ego is
//                 drive.pull_out.time_to_reach s from the car, it sets off towards puller_speed
//                 and across into the ego's lane over drive.pull_out.lane_change s (SUMO's
//                 lanechange.duration for this scene; the other scenes change lanes in a step).
//
// Scripted vehicles other than the ego drive blind (SpeedMode::kPhysical at a set speed): a foe
// that yields would rescue a blind ego. The ego is the planner's (codiff drive sets its speed);
// it starts in kPhysical too, with its deceleration bound raised to its class's emergency one.
// So do its followers (drive.followers: "follower_1".. behind it in its lane, at its speed,
// follower_headway s apart; stopped_lead moves its whole scene down the road to fit them).
//
//   std::unique_ptr<Typology> scene = MakeTypology(scenario, seed);
//   scene->Setup(&session, &roads);       // before the first step
//   scene->BeforeStep(&session, world);   // each step, from the last step's world

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "sim/road_geometry.h"
#include "sim/scenario.h"
#include "sim/sumo_session.h"
#include "sim/world_state.h"

namespace codiff::sim {

class Typology {
 public:
  virtual ~Typology() = default;
  /// Puts the scene's vehicles on the road and adds its buildings to `roads` (as polygons of
  /// type "building", which the LiDAR world extrudes). @throws codiff::Error naming the scenario
  /// file when the network lacks the edges or junction the scene needs.
  virtual void Setup(SumoSession* session, RoadGeometry* roads) = 0;
  /// The scene's timed events, before each step, from the last step's world.
  virtual void BeforeStep(SumoSession* session, const WorldState& world) = 0;
  /// The actors the ego must not hit: what minimum distance and time to collision are to.
  virtual std::vector<std::string> Conflicting() const = 0;
  /// Metres the ego's front has to cover from its start for the scene to be done: 40 m past the
  /// junction (crossing), or to 2 m behind the stopped car (stopped_lead, whose lane it blocks).
  virtual double GoalDistance() const = 0;
  /// Whether reaching the goal ends the episode (past the conflict), or the ego stays in it.
  virtual bool EndsAtGoal() const = 0;
  /// What this seed drew, by name (m/s, s, m), for the report.
  const std::vector<std::pair<std::string, double>>& drawn() const { return drawn_; }

 protected:
  std::vector<std::pair<std::string, double>> drawn_;
};

/// The scene of `scenario.drive.typology` for `seed`; null without a typology.
std::unique_ptr<Typology> MakeTypology(const Scenario& scenario, std::int64_t seed);

/// The speed the planner starts the ego at (the scene's drawn ego speed), m/s.
double InitialEgoSpeed(const Typology& typology);

}  // namespace codiff::sim
