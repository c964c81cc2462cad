#pragma once
// A closed-loop study: every seed × perception source of a drive scene as one episode each
// (episode.h), reported together (report.h). `codiff drive` and the Python module's codiff.Drive
// run through here.
//
//   DriveStudySpec spec;
//   spec.scenario = "scenarios/drive/crossing.yaml";
//   spec.seeds = {11, 12, 13};
//   spec.sources = {"truth-all", "none", "late/pcm"};
//   DriveReport report = RunDriveStudy(spec, {FindShippedWeights});

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/drive/report.h"
#include "pipeline/run/run_episodes.h"
#include "pipeline/run/run_spec.h"

namespace codiff::pipeline::drive {

struct DriveStudySpec {
  std::string scenario;             ///< a scene with drive.typology
  std::vector<std::int64_t> seeds;  ///< empty: the scene's random_seed
  std::vector<std::string> sources{"truth-all", "truth-visible", "none", "late"};
  std::optional<int> frames;  ///< ticks per episode at most (unset: the scene's)
  /// What the method sources run with: weights, fusion_weights, one noise level, delay_ms,
  /// attackers, defence, threads. Its scenario, seeds, methods and aligners are ignored: the
  /// sources decide the methods and aligners.
  RunSpec run;
  std::string video;  ///< a folder for one bird's-eye video per episode, or ""
  /// Each method source also watches each seed with the ego SUMO-driven (DriveOptions::
  /// open_loop): its row's open-loop AP beside the closed-loop one.
  bool open_loop = false;
  bool progress_bars = false;
};

/// @throws codiff::Error naming the setting (as `options.where` names it) before any episode.
DriveReport RunDriveStudy(const DriveStudySpec& spec, RunOptions options);

}  // namespace codiff::pipeline::drive
