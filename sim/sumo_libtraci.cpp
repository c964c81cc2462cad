// The TraCI backend: the same API as libsumo, over a socket to a sumo server.
#include <libsumo/libtraci.h>

#include "sim/sumo_session_impl.h"

namespace codiff::sim {

std::unique_ptr<SumoSession> ConnectTraci(const std::string& host, int port,
                                          const std::vector<std::string>& arguments) {
  if (port == 0) {
    std::vector<std::string> command{"sumo"};
    command.insert(command.end(), arguments.begin(), arguments.end());
    Guard("traci", "starting a sumo server", [&] { libtraci::Simulation::start(command); });
  } else {
    Guard("traci", "connecting to sumo at " + host + ":" + std::to_string(port), [&] {
      libtraci::Simulation::init(port, /*numRetries=*/10, host);
    });
  }
  return std::make_unique<SessionImpl>("traci");
}

}  // namespace codiff::sim
