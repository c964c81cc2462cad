#include "sim/traffic.h"

#include <cmath>

#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/progress.h"
#include "sim/sumo_convert.h"

namespace codiff::sim {

namespace {

std::unique_ptr<SumoSession> StartSession(const Scenario& s, const SumoInputs& inputs,
                                          std::int64_t seed) {
  const std::vector<std::string> arguments = SumoArguments(s, inputs, seed);
  try {
    if (s.sumo.backend == "traci") {
      return ConnectTraci(s.sumo.host, s.sumo.port, arguments, s.sumo.timeout);
    }
    return StartLibsumo(arguments);
  } catch (const Error& e) {
    // A failed connection names its own fields (sumo.host, sumo.port).
    if (s.sumo.backend == "traci" && s.sumo.port != 0) {
      throw MakeError(s.source_file, ": ", e.what());
    }
    throw MakeError(s.source_file, ": 'sumo.backend' ", s.sumo.backend, ": ", e.what());
  }
}

Agent RsuAgent(const Scenario& s, std::size_t index, SumoSession* session) {
  const RsuConfig& r = s.rsus[index];
  Eigen::Vector3d junction;
  try {
    junction = session->JunctionPosition(r.junction);
  } catch (const Error& e) {
    throw MakeError(s.source_file, ": 'rsus[", index, "].junction': no junction '", r.junction,
                    "' in the network (", e.what(), ")");
  }
  Agent agent;
  agent.id = -static_cast<int>(index) - 1;
  agent.kind = AgentKind::kRsu;
  agent.lidar.position = junction + Eigen::Vector3d(r.offset[0], r.offset[1], r.mast_height);
  agent.lidar.yaw = r.face_junction ? std::atan2(-r.offset[1], -r.offset[0])
                                    : WrapAngle(r.heading * M_PI / 180.0);
  return agent;
}

}  // namespace

Actor ActorFromSumo(const SumoVehicleSample& sample, const SumoVehicleInfo& info) {
  Actor actor;
  actor.id = sample.id;
  if (!ActorClassFromSumoVClass(info.vclass, &actor.cls)) {
    throw MakeError("vehicle '", sample.id, "': SUMO vClass '", info.vclass,
                    "' is not one codiff models (passenger, delivery, truck, bus, motorcycle, "
                    "bicycle)");
  }
  actor.yaw = YawFromCompassDegrees(sample.compass_degrees);
  actor.size = {info.length, info.width, info.height};
  actor.center = BoxCenterFromFrontBumper(sample.front_bumper, actor.yaw, info.length, info.height);
  actor.speed = sample.speed;
  actor.velocity = {sample.speed * std::cos(actor.yaw), sample.speed * std::sin(actor.yaw), 0.0};
  return actor;
}

Traffic::Traffic(const Scenario& scenario, const TrafficOptions& options)
    : scenario_(scenario),
      seed_(options.seed >= 0 ? options.seed : scenario.random_seed),
      inputs_(PrepareSumoInputs(scenario_, seed_,
                                options.cache_dir.empty() ? DefaultCacheDir() : options.cache_dir)),
      session_(StartSession(scenario_, inputs_, seed_)),
      selector_(scenario_.agents, DeriveSeed(seed_, "agents"), scenario_.source_file),
      roads_(session_->Roads()),
      typology_(MakeTypology(scenario_, seed_)) {
  if (typology_) typology_->Setup(session_.get(), &roads_);
  for (std::size_t i = 0; i < scenario_.rsus.size(); ++i) {
    rsus_.push_back(RsuAgent(scenario_, i, session_.get()));
  }
  WarmUp();
  // A scene's vehicles enter at the first step.
  if (!typology_ && session_->Vehicles().empty() && scenario_.agents.connected_vehicles > 0) {
    throw MakeError(scenario_.source_file, ": no vehicles in the network after the warm-up of ",
                    scenario_.demand.warmup, " s: check 'demand' (period ", scenario_.demand.period,
                    " s) and the network (", inputs_.net_file, ")");
  }
}

Traffic::~Traffic() = default;

void Traffic::WarmUp() {
  // Run until the network has filled; tick 0 is the step that follows. Long warm-ups (minutes
  // of wall time on a dense network) show a progress bar; the shipped ones finish in seconds.
  constexpr long kStepsWorthABar = 3000;
  const long steps = std::lround(scenario_.demand.warmup / scenario_.sumo.step);
  std::unique_ptr<ProgressBar> progress;
  if (steps >= kStepsWorthABar) progress = std::make_unique<ProgressBar>("warm-up", steps);
  for (long i = 0; i < steps; ++i) {
    session_->Step();
    if (progress) progress->Update(i + 1);
  }
  if (progress) progress->Finish();
}

int Traffic::UidOf(const std::string& vehicle_id) {
  const auto [it, inserted] = uids_.emplace(vehicle_id, next_uid_);
  if (inserted) ++next_uid_;
  return it->second;
}

std::vector<Actor> Traffic::ReadActors() {
  std::vector<Actor> actors;
  for (const SumoVehicleSample& sample : session_->Vehicles()) {
    actors.push_back(ActorFromSumo(sample, session_->Info(sample.id)));
    actors.back().uid = UidOf(sample.id);
  }
  // Forget vehicles that left; uids are never reused.
  std::map<std::string, int> present;
  for (const Actor& actor : actors) present.emplace(actor.id, actor.uid);
  uids_ = std::move(present);
  return actors;  // sorted by id, as SUMO's subscription map is
}

const WorldState& Traffic::Step() {
  if (typology_ && next_tick_ > 0) typology_->BeforeStep(session_.get(), world_);
  session_->Step();
  if (typology_) collisions_ = session_->Collisions();
  world_.time = session_->Time();
  world_.tick = next_tick_++;
  world_.actors = ReadActors();
  world_.agents = selector_.Update(world_.actors);
  world_.agents.insert(world_.agents.end(), rsus_.begin(), rsus_.end());
  return world_;
}

}  // namespace codiff::sim
