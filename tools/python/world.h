#pragma once
// codiff.World and codiff.Tick (world.cpp), shared with the Channel (channel.cpp), which
// receives a World's ticks.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "pipeline/frame_source.h"
#include "pipeline/frames.h"
#include "sim/scenario.h"
#include "tools/python/bindings.h"

namespace codiff::python {

/// A tick's frame, shared by its Tick, its Agents and every array that views their points.
using SharedFrame = std::shared_ptr<const pipeline::CooperativeFrame>;

struct Tick {
  SharedFrame frame;
};

/// One agent of a tick.
struct Agent {
  SharedFrame frame;
  std::size_t index = 0;
  const pipeline::AgentFrame& get() const { return frame->agents[index]; }
};

/// The traffic and the LiDAR of one scenario; the simulation ends (SUMO closes) at the last tick
/// or at close(). libsumo runs one simulation per process: close one World before the next.
class World {
 public:
  /// `overrides`: scenario settings read over the file's. @throws codiff::Error
  World(const std::string& scenario, std::optional<std::int64_t> seed, const py::dict& overrides);
  /// The next tick, or none after the scenario's last one.
  std::optional<Tick> Step();
  void Close() { source_.reset(); }
  bool closed() const { return source_ == nullptr; }
  const std::string& path() const { return path_; }                  ///< the scenario file
  const std::optional<std::int64_t>& seed() const { return seed_; }  ///< none: the scenario's
  const sim::Scenario& scenario() const { return scenario_; }        ///< with the overrides
  const std::string& description() const { return description_; }

 private:
  std::string path_;
  std::optional<std::int64_t> seed_;
  sim::Scenario scenario_;
  std::unique_ptr<pipeline::SimulatedFrames> source_;
  std::string description_;
};

}  // namespace codiff::python
