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
//   CooperativeReport report = MakeCooperativeReport(all, options, source, settings);  // runner.h

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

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

struct CooperativeTally {
  using CellKey = std::tuple<std::string, std::string, double>;  ///< method, aligner, noise
  struct CellCost {  ///< the ego's fusion time and the messages it fused
    double milliseconds = 0, bits = 0;
    std::int64_t frames = 0, messages = 0;
    double age_ms = 0;  ///< the messages' ages on arrival, summed
  };
  std::map<CellKey, std::vector<EvalFrame>> cells;  ///< frames named "EPISODE:TICK"
  std::map<CellKey, CellCost> costs;
  /// Of the messages each cell's method received (the same for every method of a link group).
  std::map<CellKey, PoseErrors> pose_errors;
  std::map<CellKey, DefenceStats> defence;
  std::int64_t frames = 0;         ///< evaluated ticks
  std::set<std::string> episodes;  ///< begun; empty: one unnamed episode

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
