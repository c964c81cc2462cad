#pragma once
// What a cooperative run accumulates, cell by cell (method x aligner x noise level): the scored
// frames, the relative-pose errors and the defence's counts of the messages the method received
// (with a link model each group of methods receives its own), the ego's fusion cost. The report
// (AP, intervals, comparisons) is a function of a tally, so runs over disjoint episodes can be
// pooled after the fact: `codiff sweep` runs one job per episode, writes each job's tally as JSON
// and merges them into the report one run over all episodes would give.
//
//   CooperativeTally all;
//   for (const std::string& file : job_files) all.Merge(ReadTallyJson(ReadFile(file), file), file);
//   const CellTally* late = all.Find("late", calib::AlignerKind::kPcm, 0.4);
//   CooperativeReport report = MakeCooperativeReport(all, options, source, settings);  // runner.h

#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/cooperative/defence.h"
#include "pipeline/evaluator.h"

namespace codiff::pipeline {

/// Relative-pose errors of the delivered senders, before and after calibration.
struct PoseErrors {
  std::vector<double> before_m, before_deg, after_m, after_deg;
  std::int64_t fallbacks = 0, senders = 0;
  double milliseconds = 0.0;  ///< Calibrate() time, summed
  std::int64_t calls = 0;
  std::map<std::string, int> reasons;  ///< fallbacks by calib::FallbackName
  void Add(const PoseErrors& other);   ///< pools `other`'s senders into these
};

/// A cell of a cooperative run: one method, the aligner that placed what it received (none for
/// ego-only, which receives nothing) and one noise level, by its index in the run's levels.
struct CellKey {
  std::string method;                         ///< a method of the registry (methods.h)
  std::optional<calib::AlignerKind> aligner;  ///< nullopt: ego-only
  int noise = 0;                              ///< index into CooperativeTally::noise_levels
  bool operator<(const CellKey& o) const {
    return std::tie(method, aligner, noise) < std::tie(o.method, o.aligner, o.noise);
  }
  bool operator==(const CellKey& o) const {
    return std::tie(method, aligner, noise) == std::tie(o.method, o.aligner, o.noise);
  }
};

/// The ego's fusion time and the messages it fused, summed over a cell's frames.
struct CellCost {
  double milliseconds = 0, bits = 0;
  std::int64_t frames = 0, messages = 0;
  double age_ms = 0;  ///< the messages' ages on arrival, summed
  void Add(const CellCost& other);
};

/// What one cell accumulates.
struct CellTally {
  std::vector<EvalFrame> frames;  ///< scored, named "EPISODE:TICK"
  CellCost cost;                  ///< fusing cells only
  /// Of the messages the cell's method received (the same for every method of a link group);
  /// receiving cells only.
  PoseErrors pose_errors;
  DefenceStats defence;
  /// Why the cell stopped, "" while it runs: a method registered at run time that threw or
  /// returned what the runner refuses. A failed cell fuses nothing more and reports no AP; the
  /// run's other cells go on.
  std::string failure;
  void Add(const CellTally& other);  ///< pools `other`'s frames (appended) and counts
};

struct CooperativeTally {
  std::vector<double> noise_levels;  ///< σ of each noise index, in the run's order
  std::map<CellKey, CellTally> cells;
  std::int64_t frames = 0;         ///< evaluated ticks
  std::set<std::string> episodes;  ///< begun; empty: one unnamed episode

  /// The key of (method, aligner, noise σ). @throws codiff::Error for a σ the run has not.
  CellKey Key(const std::string& method, std::optional<calib::AlignerKind> aligner,
              double noise) const;
  /// The cell of (method, aligner, noise σ), or null.
  const CellTally* Find(const std::string& method, std::optional<calib::AlignerKind> aligner,
                        double noise) const;
  /// σ of a cell.
  double NoiseOf(const CellKey& key) const { return noise_levels.at(key.noise); }

  /// Pools `other`'s episodes into this tally (frames appended in `other`'s order).
  /// @throws codiff::Error naming `source` if an episode is in both or the cells differ (other
  /// methods, aligners or noise levels: the pooled report would compare unequal frame sets).
  void Merge(const CooperativeTally& other, const std::string& source);
};

/// The tally as JSON; every number reads back exactly (ReadTallyJson).
std::string TallyJson(const CooperativeTally& tally);
/// @throws codiff::Error naming `source` and the field on malformed input.
CooperativeTally ReadTallyJson(const std::string& text, const std::string& source);

}  // namespace codiff::pipeline
