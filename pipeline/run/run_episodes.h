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
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/cooperative/runner.h"
#include "pipeline/cooperative/tally.h"
#include "pipeline/evaluator.h"
#include "pipeline/run/run_spec.h"
#include "sim/scenario.h"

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

/// A spec's scenario, weights and runner, loaded and ready for frames: RunEpisodes feeds it each
/// seed's episode; the Python module's Channel feeds it the ticks of a World it steps itself.
class LoadedRun {
 public:
  /// `scenario`: the scenario the caller simulates, with the spec's channel overrides (delay,
  /// link, attackers) applied over it; null: the spec's file. @throws codiff::Error as
  /// RunEpisodes.
  LoadedRun(const RunSpec& spec, const RunOptions& options,
            const sim::Scenario* scenario = nullptr);
  ~LoadedRun();
  LoadedRun(const LoadedRun&) = delete;
  LoadedRun& operator=(const LoadedRun&) = delete;

  CooperativeRunner& runner();
  const sim::Scenario& scenario() const;  ///< with the spec's overrides
  /// What the runner accumulated, with `sources` (the frame sources' descriptions) beside it.
  RunOutcome Outcome(const std::string& sources) const;

 private:
  struct Parts;
  std::unique_ptr<Parts> parts_;
};

}  // namespace codiff::pipeline
