#include "pipeline/drive/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <tuple>

namespace codiff::pipeline::drive {

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// AP@0.5 and AP@0.7 over every frame of `runs`; unset without frames.
std::pair<std::optional<double>, std::optional<double>> ApOf(
    const std::vector<const EpisodeResult*>& runs, const EvalOptions& options) {
  std::vector<EvalFrame> frames;
  for (const EpisodeResult* r : runs)
    frames.insert(frames.end(), r->frames.begin(), r->frames.end());
  if (frames.empty()) return {};
  const EvalResult ap = Evaluate(frames, options);
  return {ap.Ap(0.5), ap.Ap(0.7)};
}

DriveRow RowOf(const std::string& source, const std::vector<const EpisodeResult*>& runs,
               const std::map<std::int64_t, bool>& none_collided, const EvalOptions& options) {
  DriveRow row;
  row.source = source;
  row.episodes = static_cast<int>(runs.size());
  int collided = 0;
  double wall = 0;
  std::vector<double> ttc, distance, tracked;
  for (const EpisodeResult* r : runs) {
    collided += r->collided ? 1 : 0;
    row.mean_score += r->score / runs.size();
    row.mean_completion += r->route_completion / runs.size();
    row.hard_brakes_per_episode += static_cast<double>(r->hard_brakes) / runs.size();
    row.max_deceleration = std::max(row.max_deceleration, r->max_deceleration);
    wall += r->wall_seconds;
    if (std::isfinite(r->min_ttc)) ttc.push_back(r->min_ttc);
    if (std::isfinite(r->min_distance)) distance.push_back(r->min_distance);
    if (std::isfinite(r->first_tracked_distance)) {
      tracked.push_back(r->first_tracked_distance);
    } else if (std::isinf(r->first_tracked_distance)) {
      ++row.never_tracked;  // NaN: a job file from before the warning was recorded
    }
  }
  row.collisions = WilsonInterval(collided, row.episodes);
  row.episodes_per_hour = wall > 0 ? 3600.0 * row.episodes / wall : 0.0;
  row.median_min_ttc = Median(ttc);
  row.median_min_distance = Median(distance);
  row.median_first_tracked = Median(tracked);
  std::tie(row.ap50, row.ap70) = ApOf(runs, options);
  if (!none_collided.empty() && source != "none") {
    row.worse_than_none = row.better_than_none = 0;
    for (const EpisodeResult* r : runs) {
      const auto none = none_collided.find(r->seed);
      if (none == none_collided.end()) continue;
      row.worse_than_none += r->collided && !none->second ? 1 : 0;
      row.better_than_none += !r->collided && none->second ? 1 : 0;
    }
  }
  return row;
}

nlohmann::ordered_json Finite(double x) {
  return std::isfinite(x) ? nlohmann::ordered_json(x) : nlohmann::ordered_json();
}

}  // namespace

Proportion WilsonInterval(int k, int n) {
  Proportion p;
  p.k = k, p.n = n;
  if (n <= 0) return p;
  constexpr double z = 1.959963984540054;  // the normal's 97.5 % quantile
  const double phat = static_cast<double>(k) / n, z2n = z * z / n;
  const double centre = (phat + z2n / 2) / (1 + z2n);
  const double half = z * std::sqrt(phat * (1 - phat) / n + z2n / (4 * n)) / (1 + z2n);
  p.value = phat;
  p.low = std::max(0.0, centre - half);
  p.high = std::min(1.0, centre + half);
  return p;
}

DriveReport MakeDriveReport(std::vector<EpisodeResult> episodes, const EvalOptions& options,
                            std::string description,
                            std::vector<std::pair<std::string, std::string>> settings) {
  DriveReport report;
  report.description = std::move(description);
  report.settings = std::move(settings);
  report.episodes = std::move(episodes);
  std::vector<std::string> order;
  std::map<std::string, std::vector<const EpisodeResult*>> by_source, open_by_source;
  std::map<std::int64_t, bool> none_collided;
  for (const EpisodeResult& r : report.episodes) {
    if (r.open_loop) {
      open_by_source[r.source].push_back(&r);
      continue;
    }
    if (by_source.count(r.source) == 0) order.push_back(r.source);
    by_source[r.source].push_back(&r);
    if (r.source == "none") none_collided[r.seed] = r.collided;
  }
  for (const std::string& source : order) {
    report.rows.push_back(RowOf(source, by_source.at(source), none_collided, options));
    const auto open = open_by_source.find(source);
    if (open != open_by_source.end()) {
      std::tie(report.rows.back().open_ap50, report.rows.back().open_ap70) =
          ApOf(open->second, options);
    }
  }
  return report;
}

std::string WarningText(const DriveRow& r) {
  std::string text = "-";
  if (std::isfinite(r.median_first_tracked)) {
    char median[16];
    std::snprintf(median, sizeof(median), "%.1f", r.median_first_tracked);
    text = median;
  }
  if (r.never_tracked > 0) text += " (" + std::to_string(r.never_tracked) + "-)";
  return text;
}

std::string DriveReport::Table() const {
  std::string out = description + "\n";
  char line[400];
  std::snprintf(line, sizeof(line), "%-18s %4s %-22s %6s %6s %8s %8s %9s %6s %7s %6s %6s %7s %s\n",
                "source", "eps", "collisions [95% CI]", "score", "route", "minTTC s", "minDist",
                "tracked@m", "hardbr", "maxdec", "AP50", "AP70", "oAP50", "vs none (worse/better)");
  out += line;
  const auto ap = [](const std::optional<double>& a) {
    char t[16];
    std::snprintf(t, sizeof(t), "%.3f", a.value_or(0));
    return a ? std::string(t) : std::string("-");
  };
  for (const DriveRow& r : rows) {
    char rate[64], versus[32] = "-";
    std::snprintf(rate, sizeof(rate), "%d/%d %.2f [%.2f,%.2f]", r.collisions.k, r.collisions.n,
                  r.collisions.value, r.collisions.low, r.collisions.high);
    if (r.worse_than_none >= 0) {
      std::snprintf(versus, sizeof(versus), "%d/%d", r.worse_than_none, r.better_than_none);
    }
    const std::string tracked = WarningText(r);
    std::snprintf(line, sizeof(line),
                  "%-18s %4d %-22s %6.1f %6.2f %8.2f %8.2f %9s %6.2f %7.2f %6s %6s %7s %s\n",
                  r.source.c_str(), r.episodes, rate, r.mean_score, r.mean_completion,
                  r.median_min_ttc, r.median_min_distance, tracked.c_str(),
                  r.hard_brakes_per_episode, r.max_deceleration, ap(r.ap50).c_str(),
                  ap(r.ap70).c_str(), ap(r.open_ap50).c_str(), versus);
    out += line;
  }
  return out;
}

std::string RowJson(const DriveRow& r) {
  const nlohmann::ordered_json j{
      {"source", r.source},
      {"episodes", r.episodes},
      {"collisions", r.collisions.k},
      {"collision_rate", r.collisions.value},
      {"collision_rate_95", {r.collisions.low, r.collisions.high}},
      {"mean_score", r.mean_score},
      {"mean_route_completion", r.mean_completion},
      {"median_min_ttc_s", Finite(r.median_min_ttc)},
      {"median_min_distance_m", Finite(r.median_min_distance)},
      {"median_first_tracked_distance_m", Finite(r.median_first_tracked)},
      {"never_tracked", r.never_tracked},
      {"hard_brakes_per_episode", r.hard_brakes_per_episode},
      {"max_deceleration", r.max_deceleration},
      {"episodes_per_hour", r.episodes_per_hour},
      {"closed_loop_ap50", r.ap50 ? nlohmann::ordered_json(*r.ap50) : nullptr},
      {"closed_loop_ap70", r.ap70 ? nlohmann::ordered_json(*r.ap70) : nullptr},
      {"open_loop_ap50", r.open_ap50 ? nlohmann::ordered_json(*r.open_ap50) : nullptr},
      {"open_loop_ap70", r.open_ap70 ? nlohmann::ordered_json(*r.open_ap70) : nullptr},
      {"collided_where_none_did_not", r.worse_than_none},
      {"safe_where_none_collided", r.better_than_none}};
  return j.dump();
}

std::string DriveReport::Json() const {
  nlohmann::ordered_json j;
  j["source"] = description;
  nlohmann::ordered_json s = nlohmann::ordered_json::object();
  for (const auto& [k, v] : settings) s[k] = v;
  j["settings"] = s;
  j["score_formula"] = "100 x route_completion x 0.6^collisions x 0.95^hard_brakes";
  j["rows"] = nlohmann::ordered_json::array();
  for (const DriveRow& r : rows) {
    j["rows"].push_back(nlohmann::ordered_json::parse(RowJson(r)));
  }
  j["episodes"] = nlohmann::ordered_json::array();
  for (const EpisodeResult& e : episodes) {
    nlohmann::ordered_json drawn = nlohmann::ordered_json::object();
    for (const auto& [k, v] : e.drawn) drawn[k] = v;
    nlohmann::ordered_json controlled = nlohmann::ordered_json::array();
    for (const ControlledOutcome& c : e.controlled) {
      controlled.push_back({{"id", c.id},
                            {"planned_ticks", c.planned_ticks},
                            {"travelled_m", c.travelled},
                            {"hard_brakes", c.hard_brakes},
                            {"max_deceleration", c.max_deceleration},
                            {"final_speed", c.final_speed}});
    }
    j["episodes"].push_back({{"source", e.source},
                             {"open_loop", e.open_loop},
                             {"seed", e.seed},
                             {"drawn", drawn},
                             {"end", e.end},
                             {"collider", e.collider},
                             {"collided_with", e.collided_with},
                             {"collision_time_s", e.collided ? Finite(e.collision_time) : nullptr},
                             {"min_distance_m", Finite(e.min_distance)},
                             {"min_ttc_s", Finite(e.min_ttc)},
                             {"first_tracked_s", Finite(e.first_tracked_time)},
                             {"first_tracked_distance_m", Finite(e.first_tracked_distance)},
                             {"hard_brakes", e.hard_brakes},
                             {"max_deceleration", e.max_deceleration},
                             {"route_completion", e.route_completion},
                             {"travel_time_s", e.travel_time},
                             {"score", e.score},
                             {"wall_s", e.wall_seconds},
                             {"controlled", controlled}});
  }
  return j.dump(2) + "\n";
}

}  // namespace codiff::pipeline::drive
