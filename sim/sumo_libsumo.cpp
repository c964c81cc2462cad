// The in-process SUMO backend.
#include <libsumo/libsumo.h>

#include <atomic>

#include "sim/sumo_session_impl.h"

namespace codiff::sim {

namespace {

// libsumo holds one simulation per process: a second Simulation::start() silently replaces the
// first, and both sessions would then step the same (newest) simulation.
std::atomic<bool> g_libsumo_running{false};

// The libsumo session, which frees the process's one simulation when it closes.
class LibsumoSession final : public SumoSession {
 public:
  explicit LibsumoSession(std::unique_ptr<SumoSession> impl) : impl_(std::move(impl)) {}
  LibsumoSession(const LibsumoSession&) = delete;
  LibsumoSession& operator=(const LibsumoSession&) = delete;
  LibsumoSession(LibsumoSession&&) = delete;
  LibsumoSession& operator=(LibsumoSession&&) = delete;
  ~LibsumoSession() override {
    impl_.reset();
    g_libsumo_running = false;
  }
  void Step() override { impl_->Step(); }
  double Time() override { return impl_->Time(); }
  std::vector<SumoVehicleSample> Vehicles() override { return impl_->Vehicles(); }
  const SumoVehicleInfo& Info(const std::string& id) override { return impl_->Info(id); }
  Eigen::Vector3d JunctionPosition(const std::string& id) override {
    return impl_->JunctionPosition(id);
  }
  RoadGeometry Roads() override { return impl_->Roads(); }
  int PendingVehicles() override { return impl_->PendingVehicles(); }

 private:
  std::unique_ptr<SumoSession> impl_;
};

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
    return std::make_unique<LibsumoSession>(std::make_unique<SessionImpl>("libsumo"));
  } catch (...) {
    g_libsumo_running = false;
    throw;
  }
}

}  // namespace codiff::sim
