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
  // AP straight from the cell's frames: the report's bootstrap intervals are not needed here.
  const CellTally* cell = runner.tally().Find(method, calib::AlignerKind::kNone, 0.0);
  ValidationScore score;
  if (cell == nullptr || !cell->failure.empty()) {
    throw MakeError("fusion validation of ", method, ": the cell did not run",
                    cell == nullptr ? std::string() : " (" + cell->failure + ")");
  }
  const EvalResult result = Evaluate(cell->frames, runner.ReportOptions());
  score.ap50 = result.Ap(0.5);
  score.ap70 = result.Ap(0.7);
  for (const EvalFrame& f : cell->frames) {
    for (const GtBox& g : f.ground_truth) score.boxes += g.visible;
  }
  score.frames = static_cast<std::int64_t>(cell->frames.size());
  score.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return score;
}

}  // namespace codiff::pipeline
