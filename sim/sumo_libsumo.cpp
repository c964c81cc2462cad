// The in-process SUMO backend.
#include <libsumo/libsumo.h>

#include <atomic>

#include "sim/sumo_session_impl.h"

namespace codiff::sim {

namespace {

// libsumo holds one simulation per process: a second Simulation::start() silently replaces the
// first, and both sessions would then step the same (newest) simulation.
std::atomic<bool> g_libsumo_running{false};

}  // namespace

std::unique_ptr<SumoSession> StartLibsumo(const std::vector<std::string>& arguments) {
  if (g_libsumo_running.exchange(true)) {
    throw Error(
        "libsumo: a SUMO simulation is already running in this process (libsumo holds one): "
        "close it before starting another, or use the TraCI backend");
  }
  try {
    std::vector<std::string> command{"sumo"};
    command.insert(command.end(), arguments.begin(), arguments.end());
    Guard("libsumo", "starting SUMO", [&] { libsumo::Simulation::start(command); });
    // Vehicles inserted at time 0 are only reported as departed by the first step.
    // Closing frees the process's one simulation.
    return std::make_unique<SessionImpl>("libsumo", nullptr, [] { g_libsumo_running = false; });
  } catch (...) {
    g_libsumo_running = false;
    throw;
  }
}

}  // namespace codiff::sim
