#pragma once
// codiff drive's report over episodes: per perception source, the collision rate with its Wilson
// 95 % interval, the driving metrics, the closed-loop AP of a method's own frames, and each
// source's collisions against ego-only's paired by seed.
//
//   DriveReport report = MakeDriveReport(episodes, ReportOptions, description);
//   std::printf("%s", report.Table().c_str());  // and report.Json()

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/drive/episode.h"
#include "pipeline/evaluator.h"

namespace codiff::pipeline::drive {

/// A proportion k / n with its Wilson score 95 % interval (Wilson 1927).
struct Proportion {
  int k = 0, n = 0;
  double value = 0, low = 0, high = 0;
};
Proportion WilsonInterval(int k, int n);

struct DriveRow {
  std::string source;
  int episodes = 0;
  Proportion collisions;
  double mean_score = 0;
  double mean_completion = 0;
  double median_min_ttc = 0;       ///< s, over episodes that closed on a conflicting actor
  double median_min_distance = 0;  ///< m
  /// m: the median EpisodeResult::first_tracked_distance over the episodes whose ego tracked a
  /// conflicting actor (the warning), and the episodes whose ego never did.
  double median_first_tracked = 0;
  int never_tracked = 0;
  double hard_brakes_per_episode = 0;
  double max_deceleration = 0;       ///< m/s², the largest realised in any episode
  double episodes_per_hour = 0;      ///< 3600 / the mean wall time of an episode (this machine)
  std::optional<double> ap50, ap70;  ///< closed-loop, over the episodes' own frames (methods)
  /// Open-loop, over the frames of the same seeds with the ego SUMO-driven (methods, when the
  /// study ran them: DriveStudySpec::open_loop).
  std::optional<double> open_ap50, open_ap70;
  /// Seeds where this source collided and ego-only (none) did not, and the other way round;
  /// both -1 without a paired ego-only run.
  int worse_than_none = -1, better_than_none = -1;
};

/// The row's median warning distance (DriveRow::median_first_tracked, one decimal) and the
/// episodes never warned: "41.5", "41.5 (3-)", "- (20-)"; "-" when no episode says.
std::string WarningText(const DriveRow& row);

struct DriveReport {
  std::string description;  ///< scenario, seeds, channel, weights: printed beside the numbers
  std::vector<std::pair<std::string, std::string>> settings;
  std::vector<DriveRow> rows;
  std::vector<EpisodeResult> episodes;
  /// Every file whose bytes the numbers depend on (the scene; a method's weights): what a drive
  /// sweep's job file records a digest of. Not part of Json().
  std::vector<std::string> files;
  std::string Table() const;
  std::string Json() const;
};

/// One row as Json() writes it in "rows" (a JSON object's text): a drive sweep's merge writes
/// its cells' rows so too.
std::string RowJson(const DriveRow& row);

/// `options`: where closed-loop AP is evaluated (the detector's grid). Open-loop episodes
/// (EpisodeResult::open_loop) give their source's row its open-loop AP only.
DriveReport MakeDriveReport(std::vector<EpisodeResult> episodes, const EvalOptions& options,
                            std::string description,
                            std::vector<std::pair<std::string, std::string>> settings);

}  // namespace codiff::pipeline::drive
