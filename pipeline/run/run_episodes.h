#pragma once
// Running a RunSpec (run_spec.h): load the weights, simulate each seed's episode (SUMO -> LiDAR,
// in memory) and run the cooperative pipeline over it (runner.h). `codiff run`, every sweep job
// and `codiff paper` run through here, so one spec gives one tally whoever asks.
//
//   RunOutcome outcome = RunEpisodes(spec, {FindShippedWeights, /*progress_bars=*/true});
//   CooperativeReport report = MakeCooperativeReport(outcome.tally, outcome.options,
//                                                    outcome.description, outcome.settings);

#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/cooperative/tally.h"
#include "pipeline/evaluator.h"
#include "pipeline/run/run_spec.h"

namespace codiff::pipeline {

struct RunOptions {
  /// The shipped weights file `name` ("pointpillars_cpu.pt", "fusion_attfuse.pt"), or "" when
  /// none is shipped; null: nothing is shipped (every file must be given in the spec).
  std::function<std::string(const std::string& name)> find_shipped;
  bool progress_bars = false;
  /// How errors name the spec's settings (flags or a file's fields).
  SpecSource where = SpecSource::Yaml("run spec");
};

struct RunOutcome {
  CooperativeTally tally;
  EvalOptions options;      ///< the report's (the detector's grid)
  std::string description;  ///< scenario, seeds, channel, weights: beside the numbers
  std::vector<std::pair<std::string, std::string>> settings;  ///< the effective configuration
  std::int64_t tcm_fallbacks = 0;  ///< codiff's frames that fell back to the base fusion
  /// Every file whose bytes the results depend on, each once: the scenario, the detector's
  /// weights, early fusion's and each feature method's (a sweep's job file records their digests).
  std::vector<std::string> files;
};

/// Validates `spec`, loads its weights and scenario, and runs every episode.
/// @throws codiff::Error on an invalid spec, file or weights, before any episode runs.
RunOutcome RunEpisodes(const RunSpec& spec, const RunOptions& options);

}  // namespace codiff::pipeline
