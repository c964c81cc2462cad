// The in-process SUMO backend.
#include <libsumo/libsumo.h>

#include "sim/sumo_session_impl.h"

namespace codiff::sim {

std::unique_ptr<SumoSession> StartLibsumo(const std::vector<std::string>& arguments) {
  std::vector<std::string> command{"sumo"};
  command.insert(command.end(), arguments.begin(), arguments.end());
  Guard("libsumo", "starting SUMO", [&] { libsumo::Simulation::start(command); });
  auto session = std::make_unique<SessionImpl>("libsumo");
  // Vehicles inserted at time 0 are only reported as departed by the first step.
  return session;
}

}  // namespace codiff::sim
