// CooperativeRunner::Report and the report's table and JSON.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "pipeline/cooperative/methods.h"
#include "pipeline/cooperative/runner.h"
#include "pipeline/statistics.h"
#include "sim/attacker.h"

namespace codiff::pipeline {

CooperativeReport CooperativeRunner::Report(const std::string& source) const {
  return MakeCooperativeReport(tally_, ReportOptions(), source, Settings());
}

EvalOptions CooperativeRunner::ReportOptions() const {
  EvalOptions options;
  options.range = GridEvalRange(detector_.config().grid);
  return options;
}

const DetectorConfig& CooperativeRunner::DetectorSettings() const { return detector_.config(); }

namespace {

// Each episode's AP over its own frames, in the order of `frames`.
std::vector<CooperativeRow::EpisodeAp> ApByEpisode(const std::vector<EvalFrame>& frames,
                                                   const EvalOptions& options) {
  std::vector<std::string> order;
  std::map<std::string, std::vector<std::size_t>> episodes;  // frame indices, one episode each
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const std::string episode = EpisodeOf(frames[i].id);
    if (episodes.count(episode) == 0) order.push_back(episode);
    episodes[episode].push_back(i);
  }
  std::vector<CooperativeRow::EpisodeAp> out;
  for (const std::string& episode : order) {
    std::vector<EvalFrame> own;  // one episode's frames at a time
    for (const std::size_t i : episodes.at(episode)) own.push_back(frames[i]);
    const EvalResult r = Evaluate(own, options);
    CooperativeRow::EpisodeAp e{episode, r.Ap(0.5), r.Ap(0.7), std::nullopt,
                                r.rows.empty() ? 0 : r.rows[0].ground_truth};
    for (const ApRow& row : r.rows) {
      if (row.bucket == "ego:0" && std::fabs(row.iou - 0.5) < 1e-9) e.partner_ap50 = row.ap;
    }
    out.push_back(std::move(e));
  }
  return out;
}

// One cell's row: AP (with episode-bootstrap intervals when `bootstrap`), its buckets and box
// errors, and what its method received: pose errors, the defence's counts, the fusion's cost.
CooperativeRow RowOf(const CooperativeTally& tally, const CellKey& key, const CellTally& cell,
                     const EvalOptions& options, bool bootstrap) {
  CooperativeRow row;
  row.cell = key;
  row.method = key.method;
  row.aligner = key.aligner ? config::NameOf(*key.aligner) : "-";
  row.noise = tally.NoiseOf(key);
  row.failure = cell.failure;
  if (!row.failure.empty()) return row;  // its frames stop where it failed: no AP of them
  const EvalResult r = Evaluate(cell.frames, options);
  row.ap30 = r.Ap(0.3), row.ap50 = r.Ap(0.5), row.ap70 = r.Ap(0.7);
  if (bootstrap) {
    row.ap50_interval = BootstrapAp(cell.frames, 0.5, options);
    row.ap70_interval = BootstrapAp(cell.frames, 0.7, options);
    row.by_episode = ApByEpisode(cell.frames, options);
  }
  row.ground_truth = r.rows.empty() ? 0 : r.rows[0].ground_truth;
  for (const ApRow& bucket : r.rows) {
    if (bucket.bucket == "all") continue;
    (bucket.bucket.rfind("ego:", 0) == 0 ? row.by_occlusion : row.by_distance).push_back(bucket);
  }
  row.box_errors = MeasureBoxErrors(cell.frames, 0.5, options);
  const PoseErrors& e = cell.pose_errors;
  row.median_before_m = Percentile(e.before_m, 0.5);
  row.median_after_m = Percentile(e.after_m, 0.5);
  row.median_before_deg = Percentile(e.before_deg, 0.5);
  row.median_after_deg = Percentile(e.after_deg, 0.5);
  row.fallback_rate = e.senders ? static_cast<double>(e.fallbacks) / e.senders : 0.0;
  row.calibrate_ms = e.calls ? e.milliseconds / e.calls : 0.0;
  row.fallback_reasons = e.reasons;
  row.defence = cell.defence;
  const CellCost& cost = cell.cost;
  row.fuse_ms = cost.frames ? cost.milliseconds / cost.frames : 0.0;
  row.mbit_per_message = cost.messages ? cost.bits / cost.messages / 1e6 : 0.0;
  row.age_ms = cost.messages ? cost.age_ms / cost.messages : 0.0;
  row.messages_per_frame = cost.frames ? static_cast<double>(cost.messages) / cost.frames : 0.0;
  return row;
}

// "method/aligner @ noise", as comparisons and standings name a cell.
std::string CellName(const CooperativeRow& r) {
  char text[96];
  std::snprintf(text, sizeof(text), "%s/%s @ %g", r.method.c_str(), r.aligner.c_str(), r.noise);
  return text;
}

// Every fusing cell against ego-only at its noise level, against late and early with the same
// aligner and noise, and at a noise level > 0 against itself at noise 0.
void AddComparisons(const CooperativeTally& tally, const EvalOptions& options,
                    CooperativeReport* report) {
  std::map<CellKey, const CooperativeRow*> rows;
  for (const CooperativeRow& r : report->rows) {
    if (r.failure.empty()) rows[r.cell] = &r;
  }
  // What only partners see is the bucket of 0 ego points ("ego:0"), when the edges have it.
  const std::vector<int>& points = options.ego_point_edges;
  const bool partner_bucket = points.size() >= 2 && points[0] == 0 && points[1] == 1;
  const auto compare = [&](const CooperativeRow& r, const CellKey& baseline) {
    const auto b = rows.find(baseline);
    if (b == rows.end()) return;
    const std::vector<EvalFrame>& frames = tally.cells.at(r.cell).frames;
    const std::vector<EvalFrame>& base = tally.cells.at(baseline).frames;
    report->comparisons.push_back(
        {CellName(r), CellName(*b->second), BootstrapAp(frames, 0.5, options, &base),
         BootstrapAp(frames, 0.7, options, &base),
         partner_bucket ? BootstrapAp(frames, 0.5, "ego:0", options, &base) : ApInterval{}});
  };
  const auto zero = std::find(tally.noise_levels.begin(), tally.noise_levels.end(), 0.0);
  for (const CooperativeRow& r : report->rows) {
    const CellKey& cell = r.cell;
    if (!cell.aligner || !r.failure.empty()) continue;  // ego-only, or nothing to compare
    compare(r, {"none", std::nullopt, cell.noise});
    const CellKey late{"late", cell.aligner, cell.noise}, early{"early", cell.aligner, cell.noise};
    if (!(cell == late)) compare(r, late);
    if (!(cell == late) && !(cell == early)) compare(r, early);
    if (r.noise > 0 && zero != tally.noise_levels.end()) {
      compare(r, {cell.method, cell.aligner, static_cast<int>(zero - tally.noise_levels.begin())});
    }
  }
}

// Per noise level and IoU, every cell against the leader (the leader against the runner-up).
void AddStandings(const CooperativeTally& tally, const EvalOptions& options,
                  CooperativeReport* report) {
  std::map<int, std::vector<const CooperativeRow*>> by_noise;
  for (const CooperativeRow& r : report->rows) {
    if (r.failure.empty()) by_noise[r.cell.noise].push_back(&r);
  }
  for (const auto& [noise, level] : by_noise) {
    if (level.size() < 2) continue;
    // Cells without ground truth (no AP) rank last: an empty optional is below every value.
    const auto ranked = [&](std::optional<double> CooperativeRow::*ap) {
      std::vector<const CooperativeRow*> order = level;
      std::stable_sort(
          order.begin(), order.end(),
          [&](const CooperativeRow* a, const CooperativeRow* b) { return a->*ap > b->*ap; });
      return order;
    };
    const std::vector<const CooperativeRow*> at50 = ranked(&CooperativeRow::ap50),
                                             at70 = ranked(&CooperativeRow::ap70);
    for (const CooperativeRow* r : level) {
      CooperativeStanding s;
      s.cell = CellName(*r);
      s.leads50 = r == at50[0], s.leads70 = r == at70[0];
      const CooperativeRow* rival50 = s.leads50 ? at50[1] : at50[0];
      const CooperativeRow* rival70 = s.leads70 ? at70[1] : at70[0];
      s.rival50 = CellName(*rival50), s.rival70 = CellName(*rival70);
      const std::vector<EvalFrame>& frames = tally.cells.at(r->cell).frames;
      s.ap50 = BootstrapAp(frames, 0.5, options, &tally.cells.at(rival50->cell).frames);
      s.ap70 = BootstrapAp(frames, 0.7, options, &tally.cells.at(rival70->cell).frames);
      report->standings.push_back(s);
    }
  }
}

}  // namespace

CooperativeReport MakeCooperativeReport(const CooperativeTally& tally, const EvalOptions& options,
                                        const std::string& source,
                                        std::vector<std::pair<std::string, std::string>> settings) {
  CooperativeReport report;
  report.source = source;
  report.settings = std::move(settings);
  report.frames = tally.frames;
  report.episodes = std::max<int>(1, static_cast<int>(tally.episodes.size()));
  const bool bootstrap = HasInterval(report.episodes);
  for (const auto& [key, cell] : tally.cells) {
    report.rows.push_back(RowOf(tally, key, cell, options, bootstrap));
  }
  // Methods in the registry's order (methods.h); then aligner; then noise.
  const auto rank = [](const std::string& m) {
    const std::deque<MethodInfo>& methods = CooperativeMethods();
    std::size_t i = 0;
    while (i < methods.size() && methods[i].name != m) ++i;
    return i;
  };
  std::stable_sort(report.rows.begin(), report.rows.end(),
                   [&](const CooperativeRow& a, const CooperativeRow& b) {
                     return std::make_tuple(rank(a.method), a.aligner, a.noise) <
                            std::make_tuple(rank(b.method), b.aligner, b.noise);
                   });
  if (!bootstrap) return report;
  AddComparisons(tally, options, &report);
  AddStandings(tally, options, &report);
  return report;
}

const char* StandingVerdict(bool leads, const ApInterval& d) {
  if (!d.value) return "untested (no ground truth)";
  if (!HasInterval(d.episodes))
    return leads ? "first, untested (one episode)" : "behind, untested (one episode)";
  if (leads && d.low > 0) return "first";
  return d.high >= 0 ? "tied first" : "behind";
}

std::vector<std::pair<std::string, std::string>> CooperativeRunner::Settings() const {
  const auto join = [](const auto& values) {
    std::ostringstream text;
    for (const auto& v : values) text << (text.tellp() > 0 ? "," : "") << v;
    return text.str();
  };
  const auto number = [](double v) {
    std::ostringstream text;
    text << v;
    return text.str();
  };
  const auto names = [](const std::vector<calib::AlignerKind>& kinds) {
    std::vector<std::string> words;
    for (const calib::AlignerKind k : kinds) words.emplace_back(config::NameOf(k));
    return words;
  };
  const sim::ChannelConfig& c = scenario_.channel;
  std::string attackers;
  for (const sim::AttackerConfig& a : c.attackers) {
    attackers += (attackers.empty() ? "" : "; ") + sim::DescribeAttacker(a);
  }
  const calib::CalibrationConfig& k = config_.calibration;
  // With a link model each group of methods receives its own messages; each row's pose errors,
  // calibration times and defence counts are its group's.
  std::string groups;
  for (const LinkGroup& g : link_groups_) {
    groups += (groups.empty() ? "" : "; ") + g.name + ": " + join(g.methods);
  }
  return {{"methods", join(config_.methods)},
          {"link_groups", groups},
          {"aligners", join(names(config_.aligners))},
          {"noise_levels", join(config_.noise_levels)},
          {"ego", std::to_string(config_.ego)},
          {"channel.mode", c.mode},
          {"channel.noise", c.noise},
          {"channel.delay", c.delay},
          {"channel.delay_ms", number(c.delay_ms)},
          {"channel.loss", number(c.loss)},
          {"channel.range", number(c.range)},
          {"channel.link_mbps", number(c.link_mbps)},
          {"channel.attackers", attackers.empty() ? "none" : attackers},
          {"calibration.tau1", number(k.tau1)},
          {"calibration.tau2", number(k.tau2)},
          {"calibration.min_matches", std::to_string(k.min_matches)},
          {"calibration.edge_similarity", k.edge_similarity},
          {"calibration.similarity", k.similarity},
          {"calibrate_at", config::NameOf(config_.calibrate_at)},
          {"feature_frame", config::NameOf(config_.feature_frame)},
          {"defence.policy", config_.defence.policy},
          {"detector.trained_for", detector_.config().trained_for}};
}

namespace {

double Fraction(std::int64_t part, std::int64_t whole) {
  return whole ? static_cast<double>(part) / whole : 0.0;
}

// `methods` after the level, e.g. " [fcooper, attfuse]", or "".
// "  refused pcm @ 0.2: honest 2/480 (stale stamp 2), attacked 240/240 (...); boxes dropped ..."
std::string RefusalLine(const CooperativeRow& r, const std::string& methods) {
  const DefenceStats& d = r.defence;
  if (d.honest + d.attacked == 0) return "";
  std::ostringstream out;
  const auto list = [&](const std::map<std::string, int>& reasons) {
    std::string text;
    for (const auto& [reason, count] : reasons) {
      text += (text.empty() ? " (" : ", ") + reason + " " + std::to_string(count);
    }
    return text.empty() ? text : text + ")";
  };
  out << "  refused " << r.aligner << " @ " << r.noise << methods << ": honest "
      << d.honest_rejected << "/" << d.honest << list(d.honest_reasons);
  if (d.attacked) {
    out << ", attacked " << d.attacked_rejected << "/" << d.attacked << list(d.attacked_reasons);
  }
  out << "; refuted boxes dropped: honest " << d.honest_boxes_dropped << ", attacked "
      << d.attacked_boxes_dropped << "; refuted calibrations (received pose kept): honest "
      << d.honest_calibrations_refuted << ", attacked " << d.attacked_calibrations_refuted << "\n";
  return out.str();
}

// Quantiles of the per-message refuted fractions: how far apart honest and attacked senders are.
nlohmann::ordered_json Quantiles(const std::vector<double>& v) {
  nlohmann::ordered_json q;
  for (const double p : {0.05, 0.5, 0.9, 0.95, 0.99}) {
    char key[8];
    std::snprintf(key, sizeof(key), "p%02d", static_cast<int>(std::lround(p * 100)));
    q[key] = Percentile(v, p);
  }
  return q;
}

nlohmann::ordered_json DefenceJson(const DefenceStats& d) {
  return {{"honest_messages", d.honest},
          {"honest_rejected", d.honest_rejected},
          {"attacked_messages", d.attacked},
          {"attacked_rejected", d.attacked_rejected},
          {"honest_reasons", d.honest_reasons},
          {"attacked_reasons", d.attacked_reasons},
          {"honest_boxes_dropped", d.honest_boxes_dropped},
          {"attacked_boxes_dropped", d.attacked_boxes_dropped},
          {"honest_calibrations_refuted", d.honest_calibrations_refuted},
          {"attacked_calibrations_refuted", d.attacked_calibrations_refuted},
          {"honest_boxes_refuted", Quantiles(d.honest_refuted)},
          {"attacked_boxes_refuted", Quantiles(d.attacked_refuted)},
          {"honest_points_refuted", Quantiles(d.honest_points_refuted)},
          {"attacked_points_refuted", Quantiles(d.attacked_points_refuted)}};
}

nlohmann::ordered_json IntervalJson(const ApInterval& i) {
  return {{"value", ApJson(i.value)}, {"low", i.low}, {"high", i.high}, {"episodes", i.episodes}};
}

// AP@0.5 of every cell per distance bucket and per occlusion bucket, with the bucket's box count.
// The method column's width: the longest name among the rows, at least "method"'s 7.
int MethodWidth(const std::vector<CooperativeRow>& rows) {
  std::size_t width = 7;
  for (const CooperativeRow& r : rows) width = std::max(width, r.method.size());
  return static_cast<int>(width);
}

std::string BucketTable(const std::vector<CooperativeRow>& rows) {
  const int width = MethodWidth(rows);
  // The buckets, of the first cell that ran (a failed one has none; every other the same).
  const auto ran = std::find_if(rows.begin(), rows.end(),
                                [](const CooperativeRow& r) { return r.failure.empty(); });
  if (ran == rows.end()) return "";
  std::vector<const ApRow*> header;
  for (const std::vector<ApRow>* of : {&ran->by_distance, &ran->by_occlusion}) {
    for (const ApRow& b : *of) {
      if (std::fabs(b.iou - 0.5) < 1e-9) header.push_back(&b);
    }
  }
  if (header.empty()) return "";
  std::ostringstream out;
  out << "AP@0.5 by distance from the ego (m) and by the points the ego's own sweep put on the "
         "object (ego:0 = only its partners see it; GT boxes per bucket in brackets):\n";
  // Columns as wide as "no ground truth", what a bucket without boxes shows.
  char cell[64];
  std::snprintf(cell, sizeof(cell), "%-*s %-8s %6s", width, "method", "aligner", "noise");
  out << cell;
  for (const ApRow* b : header) {
    std::snprintf(cell, sizeof(cell), " %15s",
                  (b->bucket + " (" + std::to_string(b->ground_truth) + ")").c_str());
    out << cell;
  }
  out << "\n";
  for (const CooperativeRow& r : rows) {
    std::snprintf(cell, sizeof(cell), "%-*s %-8s %6.2f", width, r.method.c_str(), r.aligner.c_str(),
                  r.noise);
    out << cell;
    for (const ApRow* b : header) {
      std::string ap = "-";  // the bucket is not among the row's (every row has the same)
      for (const std::vector<ApRow>* of : {&r.by_distance, &r.by_occlusion}) {
        for (const ApRow& x : *of) {
          if (x.bucket == b->bucket && std::fabs(x.iou - 0.5) < 1e-9) ap = FormatAp(x.ap, "%.4f");
        }
      }
      std::snprintf(cell, sizeof(cell), " %15s", ap.c_str());
      out << cell;
    }
    out << "\n";
  }
  return out.str();
}

// The main table's header line.
std::string RowsHeader(int width) {
  char line[240];
  std::snprintf(line, sizeof(line),
                "%-*s %-8s %6s %7s %7s %7s %6s  %-17s %-17s %6s %7s %6s %6s %7s %8s %6s\n", width,
                "method", "aligner", "noise", "AP@0.3", "AP@0.5", "AP@0.7", "GT", "pose err m b->a",
                "pose err deg b->a", "fallbk", "cal ms", "rejH", "rejA", "fuse ms", "Mbit/msg",
                "age ms");
  return line;
}

// A cell's line of the main table: AP, then, for a fusion method, what it received and cost.
std::string RowLine(const CooperativeRow& r, int width) {
  char pose_m[32] = "-", pose_deg[32] = "-", fall[16] = "-", ms[16] = "-", rej_h[16] = "-",
       rej_a[16] = "-", fuse[16] = "-", mbit[16] = "-", age[16] = "-";
  if (!IsEgoOnly(r.method)) {
    const DefenceStats& d = r.defence;
    std::snprintf(pose_m, sizeof(pose_m), "%.3f -> %.3f", r.median_before_m, r.median_after_m);
    std::snprintf(pose_deg, sizeof(pose_deg), "%.3f -> %.3f", r.median_before_deg,
                  r.median_after_deg);
    std::snprintf(fall, sizeof(fall), "%.2f", r.fallback_rate);
    std::snprintf(ms, sizeof(ms), "%.2f", r.calibrate_ms);
    std::snprintf(fuse, sizeof(fuse), "%.1f", r.fuse_ms);
    std::snprintf(mbit, sizeof(mbit), "%.3f", r.mbit_per_message);
    std::snprintf(age, sizeof(age), "%.0f", r.age_ms);
    if (d.honest)
      std::snprintf(rej_h, sizeof(rej_h), "%.3f", Fraction(d.honest_rejected, d.honest));
    if (d.attacked) {
      std::snprintf(rej_a, sizeof(rej_a), "%.3f", Fraction(d.attacked_rejected, d.attacked));
    }
  }
  // The three AP columns, or "no ground truth" across them (no IoU has any without boxes).
  char aps[64];
  if (!r.failure.empty()) {
    std::snprintf(aps, sizeof(aps), "%-23s", "FAILED (below)");
  } else if (!r.ap30 && !r.ap50 && !r.ap70) {
    std::snprintf(aps, sizeof(aps), "%-23s", kNoGroundTruth);
  } else {
    std::snprintf(aps, sizeof(aps), "%7s %7s %7s", FormatAp(r.ap30, "%.4f").c_str(),
                  FormatAp(r.ap50, "%.4f").c_str(), FormatAp(r.ap70, "%.4f").c_str());
  }
  char line[240];
  std::snprintf(line, sizeof(line),
                "%-*s %-8s %6.2f %s %6lld  %-17s %-17s %6s %7s %6s %6s %7s %8s %6s\n", width,
                r.method.c_str(), r.aligner.c_str(), r.noise, aps,
                static_cast<long long>(r.ground_truth), pose_m, pose_deg, fall, ms, rej_h, rej_a,
                fuse, mbit, age);
  return line;
}

// Each cell's AP with its episode-bootstrap intervals, then the comparisons and the standings.
std::string IntervalLines(const CooperativeReport& report) {
  std::ostringstream out;
  char line[320];
  out << "AP over " << report.episodes
      << " episodes with episode-bootstrap 95 % intervals; differences on the same frames "
         "('better' / 'worse' only when the interval excludes 0):\n";
  const int width = MethodWidth(report.rows);
  for (const CooperativeRow& r : report.rows) {
    if (!r.failure.empty()) continue;  // listed as failed above
    std::snprintf(line, sizeof(line), "  %-*s %-8s %5.2f  AP@0.5 %s  AP@0.7 %s\n", width,
                  r.method.c_str(), r.aligner.c_str(), r.noise,
                  FormatApWithInterval(r.ap50, r.ap50_interval).c_str(),
                  FormatApWithInterval(r.ap70, r.ap70_interval).c_str());
    out << line;
  }
  out << "AP@0.5 of each episode alone (on what only partners see, ego:0, in brackets):\n";
  for (const CooperativeRow& r : report.rows) {
    if (!r.failure.empty()) continue;
    std::snprintf(line, sizeof(line), "  %-*s %-8s %5.2f ", width, r.method.c_str(),
                  r.aligner.c_str(), r.noise);
    std::string episodes = line;
    for (const CooperativeRow::EpisodeAp& e : r.by_episode) {
      episodes += " " + e.episode + " " + FormatAp(e.ap50, "%.3f");
      if (e.partner_ap50) episodes += " (" + FormatAp(e.partner_ap50, "%.2f") + ")";
    }
    out << episodes << "\n";
  }
  for (const CooperativeComparison& c : report.comparisons) {
    std::snprintf(line, sizeof(line),
                  "  %-18s - %-18s AP@0.5 %-23s %-6s  AP@0.7 %-23s %-6s  ego:0 AP@0.5 %-23s %s\n",
                  c.cell.c_str(), c.baseline.c_str(), FormatDifference(c.ap50).c_str(),
                  DifferenceVerdict(c.ap50), FormatDifference(c.ap70).c_str(),
                  DifferenceVerdict(c.ap70), FormatDifference(c.partner_ap50).c_str(),
                  DifferenceVerdict(c.partner_ap50));
    out << line;
  }
  if (!report.standings.empty()) {
    out << "Standing of each cell at its noise level: its AP minus the leader's (the leader's: "
           "minus the runner-up's):\n";
  }
  for (const CooperativeStanding& s : report.standings) {
    std::snprintf(line, sizeof(line),
                  "  %-22s AP@0.5 %-23s vs %-18s %-10s  AP@0.7 %-23s vs %-18s %s\n", s.cell.c_str(),
                  FormatDifference(s.ap50).c_str(), s.rival50.c_str(),
                  StandingVerdict(s.leads50, s.ap50), FormatDifference(s.ap70).c_str(),
                  s.rival70.c_str(), StandingVerdict(s.leads70, s.ap70));
    out << line;
  }
  return out.str();
}

// Fallbacks and refusals are the same for the methods that received the same messages (all of
// them without a link model): one line per (aligner, noise) and group, naming the methods
// where an (aligner, noise) has more than one group.
std::string FallbackLines(const std::vector<CooperativeRow>& rows) {
  using Level = std::pair<std::string, double>;
  std::map<Level, std::vector<std::pair<std::string, std::vector<const CooperativeRow*>>>> groups;
  for (const CooperativeRow& r : rows) {
    if (IsEgoOnly(r.method)) continue;
    const std::string counts =
        DefenceJson(r.defence).dump() + nlohmann::json(r.fallback_reasons).dump();
    auto& level = groups[{r.aligner, r.noise}];
    auto same = std::find_if(level.begin(), level.end(),
                             [&counts](const auto& group) { return group.first == counts; });
    if (same == level.end()) same = level.insert(level.end(), {counts, {}});
    same->second.push_back(&r);
  }
  std::ostringstream out;
  for (const auto& [level, by_counts] : groups) {
    for (const auto& [counts, members] : by_counts) {
      const CooperativeRow& r = *members.front();
      std::string methods;
      for (const CooperativeRow* m : members) methods += (methods.empty() ? "" : ", ") + m->method;
      const std::string named = by_counts.size() > 1 ? " [" + methods + "]" : "";
      if (!r.fallback_reasons.empty()) {
        out << "  fallbacks " << r.aligner << " @ " << r.noise << named << ":";
        for (const auto& [reason, count] : r.fallback_reasons) out << " " << reason << " " << count;
        out << "\n";
      }
      out << RefusalLine(r, named);
    }
  }
  return out.str();
}

// `items` as a JSON array, each written by `to_json`.
template <typename T, typename ToJson>
nlohmann::ordered_json JsonArray(const std::vector<T>& items, ToJson to_json) {
  nlohmann::ordered_json out = nlohmann::ordered_json::array();
  for (const T& item : items) out.push_back(to_json(item));
  return out;
}

nlohmann::ordered_json BucketJson(const ApRow& b) {
  return {
      {"bucket", b.bucket}, {"iou", b.iou}, {"ap", ApJson(b.ap)}, {"ground_truth", b.ground_truth}};
}

// A cell's row of the report's JSON; `intervals`: with its episode-bootstrap intervals.
nlohmann::ordered_json RowJson(const CooperativeRow& r, bool intervals) {
  nlohmann::ordered_json row{{"method", r.method},
                             {"aligner", r.aligner},
                             {"noise", r.noise},
                             {"ap30", ApJson(r.ap30)},
                             {"ap50", ApJson(r.ap50)},
                             {"ap70", ApJson(r.ap70)},
                             {"ground_truth", r.ground_truth},
                             {"pose_error_before_m", r.median_before_m},
                             {"pose_error_after_m", r.median_after_m},
                             {"pose_error_before_deg", r.median_before_deg},
                             {"pose_error_after_deg", r.median_after_deg},
                             {"fallback_rate", r.fallback_rate},
                             {"calibrate_ms", r.calibrate_ms},
                             {"fuse_ms", r.fuse_ms},
                             {"mbit_per_message", r.mbit_per_message},
                             {"age_ms", r.age_ms},
                             {"messages_per_frame", r.messages_per_frame},
                             {"box_offset_m",
                              {{"matched", r.box_errors.matched},
                               {"median_x", r.box_errors.median_offset_x_m},
                               {"median_y", r.box_errors.median_offset_y_m},
                               {"median_z", r.box_errors.median_offset_z_m}}},
                             {"fallback_reasons", r.fallback_reasons},
                             {"defence", DefenceJson(r.defence)}};
  if (!r.failure.empty()) row["failed"] = r.failure;
  row["by_distance"] = JsonArray(r.by_distance, BucketJson);
  row["by_occlusion"] = JsonArray(r.by_occlusion, BucketJson);
  if (intervals) {
    row["ap50_interval"] = IntervalJson(r.ap50_interval);
    row["ap70_interval"] = IntervalJson(r.ap70_interval);
    row["by_episode"] = JsonArray(r.by_episode, [](const CooperativeRow::EpisodeAp& e) {
      return nlohmann::ordered_json{{"episode", e.episode},
                                    {"ap50", ApJson(e.ap50)},
                                    {"ap70", ApJson(e.ap70)},
                                    {"partner_only_ap50", ApJson(e.partner_ap50)},
                                    {"ground_truth", e.ground_truth}};
    });
  }
  return row;
}

nlohmann::ordered_json ComparisonJson(const CooperativeComparison& c) {
  return {{"cell", c.cell},
          {"baseline", c.baseline},
          {"ap50_difference", IntervalJson(c.ap50)},
          {"ap70_difference", IntervalJson(c.ap70)},
          {"partner_only_ap50_difference", IntervalJson(c.partner_ap50)}};
}

nlohmann::ordered_json StandingJson(const CooperativeStanding& s) {
  return {{"cell", s.cell},
          {"ap50_rival", s.rival50},
          {"ap50_difference", IntervalJson(s.ap50)},
          {"ap50_standing", StandingVerdict(s.leads50, s.ap50)},
          {"ap70_rival", s.rival70},
          {"ap70_difference", IntervalJson(s.ap70)},
          {"ap70_standing", StandingVerdict(s.leads70, s.ap70)}};
}

}  // namespace

std::string CooperativeReport::Table() const {
  std::ostringstream out;
  out << source << ", " << frames << " frames\n";
  const int width = MethodWidth(rows);
  out << RowsHeader(width);
  for (const CooperativeRow& r : rows) out << RowLine(r, width);
  for (const CooperativeRow& r : rows) {
    if (!r.failure.empty()) out << "FAILED " << CellName(r) << ": " << r.failure << "\n";
  }
  out << BucketTable(rows);
  if (HasInterval(episodes)) out << IntervalLines(*this);
  out << FallbackLines(rows);
  out << "(noise: sigma_t m = sigma_r deg; pose errors: median relative-pose error of honest "
         "delivered senders before -> after the aligner; rejH / rejA: fraction of honest / "
         "attacked messages refused by the defence; fuse ms: the ego's fusion work per frame "
         "after every agent's own detector pass; Mbit/msg: mean fused message, float32 boxes, "
         "points or feature map; age ms: its mean age on arrival, the delay and, with a link "
         "model, "
         "its time on the air, in whole frames; AP: BEV IoU, VOC all-point, global sorting)\n";
  return out.str();
}

std::string CooperativeReport::Json() const {
  nlohmann::ordered_json rows_json = nlohmann::ordered_json::array();
  for (const CooperativeRow& r : rows) rows_json.push_back(RowJson(r, HasInterval(episodes)));
  nlohmann::ordered_json configuration = nlohmann::ordered_json::object();
  for (const auto& [key, value] : settings) configuration[key] = value;
  return nlohmann::ordered_json{{"source", source},
                                {"configuration", configuration},
                                {"frames", frames},
                                {"episodes", episodes},
                                {"rows", rows_json},
                                {"comparisons", JsonArray(comparisons, ComparisonJson)},
                                {"standings", JsonArray(standings, StandingJson)}}
             .dump(1) +
         "\n";
}

}  // namespace codiff::pipeline
