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
//
// Scripted vehicles other than the ego drive blind (SpeedMode::kPhysical at a set speed): a foe
// that yields would rescue a blind ego. The ego is the planner's (codiff drive sets its speed);
// it starts in kPhysical too, with its deceleration bound raised to its class's emergency one.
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
