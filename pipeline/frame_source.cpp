#include "pipeline/frame_source.h"

#include "lidar/lidar_world.h"
#include "pipeline/opv2v.h"
#include "sim/base/error.h"
#include "sim/traffic.h"

namespace codiff::pipeline {

SimulatedFrames::SimulatedFrames(const sim::Scenario& scenario, std::int64_t seed, int scan_every,
                                 int history_ticks)
    : scenario_(scenario), scan_every_(scan_every), history_ticks_(history_ticks) {
  if (scan_every < 1) throw MakeError("SimulatedFrames: scan_every must be >= 1");
  if (history_ticks < 0) throw MakeError("SimulatedFrames: history_ticks must be >= 0");
  sim::TrafficOptions options;
  options.seed = seed;
  traffic_ = std::make_unique<sim::Traffic>(scenario_, options);
  seed_ = traffic_->seed();
  lidar_ = std::make_unique<lidar::LidarWorld>(scenario_, traffic_->roads(), seed_);
}

SimulatedFrames::~SimulatedFrames() = default;

std::int64_t SimulatedFrames::size() const {
  return (scenario_.frames + scan_every_ - 1) / scan_every_;
}

std::string SimulatedFrames::Describe() const {
  return "scenario " + scenario_.name + " seed " + std::to_string(seed_);
}

std::optional<CooperativeFrame> SimulatedFrames::Next() {
  // At the end the simulation is closed at once: libsumo runs one per process, and the next
  // source may start while this object still lives.
  auto end = [this]() -> std::optional<CooperativeFrame> {
    traffic_.reset();
    return std::nullopt;
  };
  if (ticks_done_ >= scenario_.frames) return end();
  // Step SUMO through the ticks that are not scanned, then scan this one: an evaluated tick or
  // one at most history_ticks before the next evaluated tick.
  const auto scanned = [this](std::int64_t tick) {
    return (scan_every_ - tick % scan_every_) % scan_every_ <= history_ticks_;
  };
  const sim::WorldState* world = &traffic_->Step();
  ++ticks_done_;
  while (!scanned(world->tick)) {
    if (ticks_done_ >= scenario_.frames) return end();  // the run ends between scans
    world = &traffic_->Step();
    ++ticks_done_;
  }
  lidar_->Update(*world);
  std::vector<lidar::PointCloud> clouds;
  for (const sim::Agent& agent : world->agents) clouds.push_back(lidar_->Scan(*world, agent));
  CooperativeFrame frame = MakeFrame(*world, std::move(clouds));
  frame.history_only = world->tick % scan_every_ != 0;
  return frame;
}

DatasetFrames::DatasetFrames(const std::string& scenario_dir)
    : dir_(scenario_dir), frames_(ReadOpv2vScenario(scenario_dir)) {}

std::optional<CooperativeFrame> DatasetFrames::Next() {
  if (next_ >= frames_.size()) return std::nullopt;
  return std::move(frames_[next_++]);
}

}  // namespace codiff::pipeline
