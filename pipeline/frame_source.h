#pragma once
// Where cooperative frames come from: a live simulation (SUMO -> LiDAR, no disk) or an
// OPV2V-format dataset folder. Both yield the same CooperativeFrame, so every consumer (training,
// detection, cooperative methods, evaluation) runs unchanged on either.
//
//   SimulatedFrames source(scenario, seed);
//   while (auto frame = source.Next()) { ... }

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/frames.h"
#include "sim/scenario.h"

namespace codiff::sim {
class Traffic;
}
namespace codiff::lidar {
class LidarWorld;
}

namespace codiff::pipeline {

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  /// The next frame, or nothing at the end.
  virtual std::optional<CooperativeFrame> Next() = 0;
  /// Frames this source will yield to be evaluated (history-only ones not counted).
  virtual std::int64_t size() const = 0;
  /// "scenario <name> seed <s>" or "dataset <dir>": printed beside every result.
  virtual std::string Describe() const = 0;
};

/// A live run of `scenario` (its `frames` ticks) with `seed` (-1: the scenario's). Every
/// `scan_every`-th tick is scanned and returned; SUMO steps every tick in between. With
/// `history_ticks` > 0 the ticks up to that many before each of them are scanned and returned
/// too, marked CooperativeFrame::history_only: the data a delayed message carries
/// (sim::Channel::MaxAgeFrames), which a run that skips ticks would otherwise not have.
class SimulatedFrames : public FrameSource {
 public:
  explicit SimulatedFrames(const sim::Scenario& scenario, std::int64_t seed = -1,
                           int scan_every = 1, int history_ticks = 0);
  ~SimulatedFrames() override;
  SimulatedFrames(const SimulatedFrames&) = delete;
  SimulatedFrames& operator=(const SimulatedFrames&) = delete;
  SimulatedFrames(SimulatedFrames&&) = delete;
  SimulatedFrames& operator=(SimulatedFrames&&) = delete;
  std::optional<CooperativeFrame> Next() override;
  std::int64_t size() const override;
  std::string Describe() const override;
  const sim::Scenario& scenario() const { return scenario_; }
  /// The traffic behind the frames, for a closed loop's control calls and collisions (null once
  /// the run has ended).
  sim::Traffic* traffic() { return traffic_.get(); }

 private:
  sim::Scenario scenario_;
  int scan_every_;
  int history_ticks_;
  std::unique_ptr<sim::Traffic> traffic_;  ///< null once the run has ended (SUMO closed)
  std::int64_t seed_ = 0;
  std::unique_ptr<lidar::LidarWorld> lidar_;
  std::int64_t ticks_done_ = 0;
};

/// The frames of one OPV2V-format scenario folder (pipeline/opv2v.h), read up front.
class DatasetFrames : public FrameSource {
 public:
  explicit DatasetFrames(const std::string& scenario_dir);
  std::optional<CooperativeFrame> Next() override;
  std::int64_t size() const override { return static_cast<std::int64_t>(frames_.size()); }
  std::string Describe() const override { return "dataset " + dir_; }

 private:
  std::string dir_;
  std::vector<CooperativeFrame> frames_;
  std::size_t next_ = 0;
};

}  // namespace codiff::pipeline
