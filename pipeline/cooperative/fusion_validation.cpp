#include "pipeline/cooperative/fusion_validation.h"

#include <chrono>

#include "pipeline/cooperative/runner.h"
#include "sim/base/error.h"

namespace codiff::pipeline {

ValidationScore ValidateFusion(const Detector& single, const std::string& method,
                               const Detector& trained, std::vector<ValidationEpisode> episodes) {
  const auto start = std::chrono::steady_clock::now();
  sim::Scenario protocol;  // the defaults: no noise, delay, loss or range limit
  CooperativeConfig config;
  config.methods = {method};
  config.aligners = {calib::AlignerKind::kNone};
  config.noise_levels = {0.0};
  config.ego = 0;
  config.defence.policy = "off";
  config.Validate("fusion validation");
  CooperativeRunner runner(single, protocol, config, nullptr, {{method, &trained}});
  for (ValidationEpisode& e : episodes) {
    runner.BeginEpisode(e.name);
    while (std::optional<CooperativeFrame> frame = e.frames->Next()) {
      runner.Process(std::move(*frame));
    }
  }
  const CellTally* cell = runner.tally().Find(method, calib::AlignerKind::kNone, 0.0);
  if (cell == nullptr || !cell->failure.empty()) {
    throw MakeError("fusion validation of ", method, ": the cell did not run",
                    cell == nullptr ? std::string() : " (" + cell->failure + ")");
  }
  // AP straight from the cell's frames: the report's bootstrap intervals are not needed here.
  return ScoreFrames(cell->frames, runner.ReportOptions(), start);
}

}  // namespace codiff::pipeline
