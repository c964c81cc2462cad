// Drive sweeps: the file, the jobs, their files and the merge.
#include "pipeline/drive/drive_sweep.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "pipeline/drive/episode.h"
#include "pipeline/run/sweep.h"
#include "pipeline/run/sweep_support.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/scenario.h"

namespace codiff::pipeline::drive {

namespace fs = std::filesystem;
using nlohmann::json;
using nlohmann::ordered_json;

namespace {

// The file's top level: every setting sits under `drive`.
struct DriveSweepFile {
  DriveSweepConfig drive;
  template <class A>
  void Serialize(A* a) {
    a->Visit("drive", &drive, config::Presence::kRequired);
  }
};

// The job files' format: 1, DriveReport::Json's keys and the job's.
constexpr int kDriveJobFormat = 1;

// Each scene loaded once, a closed-loop scene, under a name no other scene of the sweep has.
std::vector<sim::Scenario> LoadScenes(const DriveSweepConfig& s, const std::string& source) {
  std::set<std::string> stems;
  std::vector<sim::Scenario> scenes;
  for (const std::string& path : s.scenes) {
    try {
      scenes.push_back(sim::LoadScenario(path));
    } catch (const Error& e) {
      throw MakeError(source, ": field 'drive.scenes': ", e.what());
    }
    if (!scenes.back().drive.enabled()) {
      throw MakeError(source, ": field 'drive.scenes': ", path,
                      " has no 'drive.typology' (a drive job runs a closed-loop scene, e.g. "
                      "scenarios/drive/crossing.yaml)");
    }
    if (!stems.insert(ScenarioStem(path)).second) {
      throw MakeError(source, ": field 'drive.scenes': two scenes named '", ScenarioStem(path),
                      "' (job files are named by scene)");
    }
  }
  return scenes;
}

// The attacks' names, and the attackers and delays on each scene.
void ValidateChannels(const DriveSweepConfig& s, const std::vector<sim::Scenario>& scenes,
                      const std::string& source) {
  for (std::size_t i = 0; i < s.attacks.size(); ++i) {
    const std::string field = source + ": field 'drive.attacks[" + std::to_string(i) + "]";
    const std::string& name = s.attacks[i].name;
    if (!IsFileNameWord(name)) {
      throw MakeError(field, ".name': expected 1-64 of [A-Za-z0-9_.-], got '", name, "'");
    }
    for (std::size_t k = 0; k < i; ++k) {
      if (s.attacks[k].name == name) throw MakeError(field, ".name': '", name, "' is listed twice");
    }
    for (const sim::Scenario& scene : scenes) {
      CheckAttackersOn(scene, s.attacks[i].attackers, field + ".attackers'");
    }
  }
  for (const double n : s.noise) {
    if (!(n >= 0) || !std::isfinite(n)) {
      throw MakeError(source, ": field 'drive.noise': expected levels >= 0, got ", n);
    }
  }
  for (const sim::Scenario& scene : scenes) {
    for (const double d : s.delays_ms) {
      if (!(d >= 0)) {
        throw MakeError(source, ": field 'drive.delays_ms': expected delays >= 0, got ", d);
      }
      CheckDelayShorterThanRun(d, s.frames.value_or(scene.frames),
                               source + ": field 'drive.delays_ms'");
    }
  }
}

// The run every method cell of `attack` shares, as RunSpec::Validate checks it (the methods,
// the weights, the defence, the threads, the frames, attackers on the ego).
void ValidateMethodRuns(const DriveSweepConfig& s, const std::string& source) {
  DriveJob job;
  for (int a = s.attacks.empty() ? -1 : 0; a < static_cast<int>(s.attacks.size()); ++a) {
    job.attack = a;
    DriveStudySpec spec = DriveJobSpec(s, job);
    RunSpec& run = spec.run;
    run.cooperative.noise_levels = s.noise;
    for (const std::string& text : s.sources) {
      const PerceptionSource p = ParseSource(text, source + ": field 'drive.sources'");
      AddRunNeeds(p, &run.cooperative.methods, &run.cooperative.aligners);
    }
    run.frames = s.frames;
    if (run.cooperative.methods.empty()) run.cooperative.methods = {"none"};
    if (run.cooperative.aligners.empty()) run.cooperative.aligners = {calib::AlignerKind::kNone};
    run.Validate(DriveJobWhere(source, job));
  }
}

// A source's name as a file's: '/' (before its aligner) as '+', anything else outside
// [A-Za-z0-9_.+-] as '-' ("coalign+late/pcm" -> "coalign+late+pcm").
std::string FileWord(std::string name) {
  for (char& c : name) {
    if (c == '/') c = '+';
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '-' && c != '.' &&
        c != '+') {
      c = '-';
    }
  }
  return name;
}

ordered_json JobJson(const DriveJob& job) {
  return {{"name", job.name},
          {"scene", job.scene},
          {"attack", job.attack_name},
          {"delay_ms", job.delay ? ordered_json(*job.delay) : ordered_json()},
          {"noise", job.noise},
          {"source", job.source}};
}

}  // namespace

bool IsDriveSweep(const std::string& text, const std::string& source) {
  const YAML::Node root = config::ParseYaml(text, source);
  return root && root.IsMap() && root["drive"];
}

void ValidateDriveSweep(const DriveSweepConfig& s, const std::string& source) {
  RequireDistinct(s.scenes, source, "drive.scenes");
  RequireDistinct(s.seeds, source, "drive.seeds");
  CheckSeeds(s.seeds, source + ": field 'drive.seeds'");
  RequireDistinct(s.sources, source, "drive.sources");
  RequireDistinct(s.noise, source, "drive.noise");
  if (!s.delays_ms.empty()) RequireDistinct(s.delays_ms, source, "drive.delays_ms");
  std::set<std::string> names;
  for (const std::string& text : s.sources) {
    const std::string name = ParseSource(text, source + ": field 'drive.sources'").Name();
    if (!names.insert(name).second) {
      throw MakeError(source, ": field 'drive.sources': '", text, "' is ", name, ", listed twice");
    }
  }
  const std::vector<sim::Scenario> scenes = LoadScenes(s, source);
  ValidateChannels(s, scenes, source);
  ValidateMethodRuns(s, source);
  ExpandDriveJobs(s);  // distinct file names
}

DriveSweepConfig ReadDriveSweep(const std::string& text, const std::string& source) {
  const DriveSweepFile file = config::ReadConfigText<DriveSweepFile>(text, source);
  ValidateDriveSweep(file.drive, source);
  return file.drive;
}

std::string DriveSweepFingerprint(const DriveSweepConfig& sweep) {
  return config::YamlWriter::WriteStruct(DriveSweepFile{sweep});
}

std::vector<DriveJob> ExpandDriveJobs(const DriveSweepConfig& sweep) {
  std::vector<std::optional<double>> delays;
  for (const double d : sweep.delays_ms) delays.emplace_back(d);
  if (delays.empty()) delays.emplace_back();
  const int attacks = std::max<int>(1, static_cast<int>(sweep.attacks.size()));
  std::vector<DriveJob> jobs;
  std::set<std::string> names;
  for (const std::string& scene : sweep.scenes) {
    for (int a = 0; a < attacks; ++a) {
      for (const std::optional<double>& delay : delays) {
        for (const double noise : sweep.noise) {
          for (const std::string& text : sweep.sources) {
            DriveJob job;
            job.index = static_cast<int>(jobs.size());
            job.scene = scene, job.stem = ScenarioStem(scene);
            if (!sweep.attacks.empty()) job.attack = a, job.attack_name = sweep.attacks[a].name;
            job.delay = delay, job.noise = noise;
            job.source = ParseSource(text, "drive sweep source").Name();
            job.name = job.stem + (job.attack_name.empty() ? "" : "_" + job.attack_name) +
                       (delay ? "_d" + NumberName(*delay) : "") + "_n" + NumberName(noise) + "_" +
                       FileWord(job.source);
            if (!names.insert(job.name).second) {
              throw MakeError("drive sweep: two cells would both write job ", job.name);
            }
            jobs.push_back(job);
          }
        }
      }
    }
  }
  return jobs;
}

DriveStudySpec DriveJobSpec(const DriveSweepConfig& sweep, const DriveJob& job) {
  DriveStudySpec spec;
  spec.scenario = job.scene;
  spec.seeds = sweep.seeds;
  spec.sources = {job.source};
  spec.frames = sweep.frames;
  spec.open_loop = sweep.open_loop;
  RunSpec& run = spec.run;
  run.models.detector = sweep.weights;
  run.models.fusion = sweep.fusion_weights;
  run.threads = sweep.threads;
  run.delay_ms = job.delay;
  run.cooperative.noise_levels = {job.noise};
  run.cooperative.defence = sweep.defence;
  if (job.attack >= 0)
    run.attackers = sweep.attacks[static_cast<std::size_t>(job.attack)].attackers;
  return spec;
}

SpecSource DriveJobWhere(const std::string& source, const DriveJob& job) {
  SpecSource where = SpecSource::Yaml(source, "drive");
  const std::string attackers =
      job.attack >= 0 ? "drive.attacks[" + std::to_string(job.attack) + "].attackers" : "drive";
  where.name = [attackers](const std::string& key) -> std::string {
    const std::string top = key.substr(0, key.find('.'));
    if (top == "methods" || top == "aligners") return "'drive.sources'";
    if (top == "attackers") return "'" + attackers + "'";
    if (top == "delay_ms") return "'drive.delays_ms'";
    return "'drive." + key + "'";
  };
  return where;
}

std::string DriveJobFile(const std::string& out_dir, const DriveJob& job) {
  return (fs::path(out_dir) / "jobs" / (job.name + ".json")).string();
}

std::string DriveJobErrorFile(const std::string& out_dir, const DriveJob& job) {
  return (fs::path(out_dir) / "jobs" / (job.name + ".error.json")).string();
}

void WriteDriveJobResult(const std::string& out_dir, const DriveSweepConfig& sweep,
                         const DriveJob& job, const DriveReport& report, double seconds) {
  fs::create_directories(fs::path(out_dir) / "jobs");
  ordered_json j = ordered_json::parse(report.Json());
  j["format"] = kDriveJobFormat;
  j["sweep"] = DriveSweepFingerprint(sweep);
  j["job"] = JobJson(job);
  j["inputs"] = InputDigests(report.files);
  j["seconds"] = seconds;
  WriteFileAtomically(DriveJobFile(out_dir, job), j.dump(2) + "\n");
  std::error_code ignored;
  fs::remove(DriveJobErrorFile(out_dir, job), ignored);
}

void WriteDriveJobError(const std::string& out_dir, const DriveSweepConfig& sweep,
                        const DriveJob& job, const std::string& error) {
  fs::create_directories(fs::path(out_dir) / "jobs");
  const ordered_json j = {
      {"sweep", DriveSweepFingerprint(sweep)}, {"job", JobJson(job)}, {"error", error}};
  WriteFileAtomically(DriveJobErrorFile(out_dir, job), j.dump(2) + "\n");
}

bool DriveJobFinished(const std::string& out_dir, const DriveSweepConfig& sweep,
                      const DriveJob& job) {
  const std::string path = DriveJobFile(out_dir, job);
  return fs::exists(path) &&
         ReadCheckedJobFile(path, DriveSweepFingerprint(sweep), job.name, kDriveJobFormat)
             .has_value();
}

namespace {

// A number of an episode as DriveReport::Json wrote it: null for one that is not finite.
double NumberOr(const json& value, double otherwise) {
  return value.is_null() ? otherwise : value.get<double>();
}

// The episodes of a job file, as RowOf reads them (no closed-loop frames: a file has none).
std::vector<EpisodeResult> EpisodesOf(const json& j) {
  std::vector<EpisodeResult> episodes;
  for (const json& e : j.at("episodes")) {
    EpisodeResult r;
    r.source = e.at("source").get<std::string>();
    r.open_loop = e.value("open_loop", false);
    r.seed = e.at("seed").get<std::int64_t>();
    for (const auto& [k, v] : e.at("drawn").items()) r.drawn.emplace_back(k, v.get<double>());
    r.end = e.at("end").get<std::string>();
    r.collided = r.end == "collision";
    r.collider = e.value("collider", std::string(r.collided ? "ego" : ""));  // before followers
    r.collided_with = e.at("collided_with").get<std::string>();
    r.collision_time = NumberOr(e.at("collision_time_s"), 0.0);
    r.min_distance = NumberOr(e.at("min_distance_m"), INFINITY);
    r.min_ttc = NumberOr(e.at("min_ttc_s"), INFINITY);
    // Files from before the warning was recorded have no key: unknown (NaN), not never (null).
    r.first_tracked_time =
        e.contains("first_tracked_s") ? NumberOr(e["first_tracked_s"], INFINITY) : NAN;
    r.first_tracked_distance = e.contains("first_tracked_distance_m")
                                   ? NumberOr(e["first_tracked_distance_m"], INFINITY)
                                   : NAN;
    r.hard_brakes = e.at("hard_brakes").get<int>();
    r.max_deceleration = e.at("max_deceleration").get<double>();
    r.route_completion = e.at("route_completion").get<double>();
    r.travel_time = e.at("travel_time_s").get<double>();
    r.score = e.at("score").get<double>();
    r.wall_seconds = e.at("wall_s").get<double>();
    episodes.push_back(std::move(r));
  }
  return episodes;
}

// A finished job's cell before its pairing: its episodes, and the closed-loop AP its row has
// (over frames its file does not hold).
DriveCell CellOf(const DriveJob& job, const json& j, const std::string& path) {
  DriveCell cell;
  cell.job = job;
  try {
    cell.episodes = EpisodesOf(j);
    cell.description = j.at("source").get<std::string>();
    const json& row = j.at("rows").at(0);
    if (!row.at("closed_loop_ap50").is_null())
      cell.row.ap50 = row["closed_loop_ap50"].get<double>();
    if (!row.at("closed_loop_ap70").is_null())
      cell.row.ap70 = row["closed_loop_ap70"].get<double>();
    if (!row.value("open_loop_ap50", json()).is_null())
      cell.row.open_ap50 = row["open_loop_ap50"].get<double>();
    if (!row.value("open_loop_ap70", json()).is_null())
      cell.row.open_ap70 = row["open_loop_ap70"].get<double>();
  } catch (const json::exception& e) {
    throw MakeError(path, ": malformed job file (", e.what(), ")");
  }
  return cell;
}

bool SameChannel(const DriveJob& a, const DriveJob& b) {
  return a.scene == b.scene && a.attack == b.attack && a.delay == b.delay && a.noise == b.noise;
}

// The cell's row from its episodes, paired by seed against `none`'s (null: no such cell) as
// MakeDriveReport pairs a study's sources.
void Pair(DriveCell* cell, const DriveCell* none) {
  std::vector<EpisodeResult> episodes = cell->episodes;
  if (none != nullptr && none != cell) {
    episodes.insert(episodes.end(), none->episodes.begin(), none->episodes.end());
  }
  const DriveReport report = MakeDriveReport(std::move(episodes), EvalOptions{}, "", {});
  for (const DriveRow& r : report.rows) {
    if (r.source != cell->job.source) continue;
    const DriveRow read = cell->row;  // its APs, over frames the file does not hold
    cell->row = r;
    cell->row.ap50 = read.ap50, cell->row.ap70 = read.ap70;
    cell->row.open_ap50 = read.open_ap50, cell->row.open_ap70 = read.open_ap70;
  }
}

}  // namespace

DriveSweepResult MergeDriveSweep(const DriveSweepConfig& sweep, const std::vector<DriveJob>& jobs,
                                 const std::string& out_dir) {
  DriveSweepResult result;
  const std::string fingerprint = DriveSweepFingerprint(sweep);
  for (const DriveJob& job : jobs) {
    const std::string path = DriveJobFile(out_dir, job);
    const std::optional<json> read =
        fs::exists(path) ? ReadCheckedJobFile(path, fingerprint, job.name, kDriveJobFormat)
                         : std::nullopt;
    if (!read) {
      const std::optional<std::string> error = RecordedJobError(DriveJobErrorFile(out_dir, job));
      if (error) {
        result.failed.emplace_back(job, *error);
      } else {
        result.missing.push_back(job);
      }
      continue;
    }
    result.cells.push_back(CellOf(job, *read, path));
    result.job_seconds += read->value("seconds", 0.0);
  }
  for (DriveCell& cell : result.cells) {
    const DriveCell* none = nullptr;
    for (const DriveCell& other : result.cells) {
      if (other.job.source == "none" && SameChannel(other.job, cell.job)) none = &other;
    }
    Pair(&cell, none);
  }
  return result;
}

namespace {

std::string DelayText(const DriveJob& job) {
  return job.delay ? NumberName(*job.delay) + " ms" : "the scene's";
}

}  // namespace

std::string DriveSweepResult::Json(const DriveSweepConfig& sweep) const {
  ordered_json cells_json = ordered_json::array();
  for (const DriveCell& c : cells) {
    cells_json.push_back({{"job", JobJson(c.job)},
                          {"seeds", sweep.seeds},
                          {"description", c.description},
                          {"row", ordered_json::parse(RowJson(c.row))}});
  }
  return MergedJson(DriveSweepFingerprint(sweep), job_seconds, "cells", std::move(cells_json),
                    failed, missing, JobJson);
}

namespace {

// A CSV field: six decimals, empty when there is no such number.
std::string Field(double value) {
  if (!std::isfinite(value)) return "";
  char text[32];
  std::snprintf(text, sizeof(text), "%.6f", value);
  return text;
}

std::string Field(const std::optional<double>& value) { return value ? Field(*value) : ""; }

}  // namespace

std::string DriveSweepResult::Csv() const {
  std::ostringstream out;
  out << "scene,attack,delay_ms,noise,source,episodes,collisions,collision_rate,collision_low,"
         "collision_high,mean_score,mean_route_completion,median_min_ttc_s,"
         "median_first_tracked_distance_m,never_tracked,"
         "hard_brakes_per_episode,collided_where_none_did_not,safe_where_none_collided,"
         "closed_loop_ap50,closed_loop_ap70,open_loop_ap50,open_loop_ap70\n";
  for (const DriveCell& c : cells) {
    const DriveRow& r = c.row;
    out << c.job.stem << "," << c.job.attack_name << ","
        << (c.job.delay ? NumberName(*c.job.delay) : "") << "," << NumberName(c.job.noise) << ","
        << r.source << "," << r.episodes << "," << r.collisions.k << ","
        << Field(r.collisions.value) << "," << Field(r.collisions.low) << ","
        << Field(r.collisions.high) << "," << Field(r.mean_score) << "," << Field(r.mean_completion)
        << "," << Field(r.median_min_ttc) << "," << Field(r.median_first_tracked) << ","
        << r.never_tracked << "," << Field(r.hard_brakes_per_episode) << "," << r.worse_than_none
        << "," << r.better_than_none << "," << Field(r.ap50) << "," << Field(r.ap70) << ","
        << Field(r.open_ap50) << "," << Field(r.open_ap70) << "\n";
  }
  return out.str();
}

namespace {

// One row of a cell's table.
std::string MarkdownRow(const DriveRow& r) {
  char line[400], versus[32] = "–", ttc[16] = "–", ap[16] = "–", open_ap[16] = "–";
  if (r.worse_than_none >= 0) {
    std::snprintf(versus, sizeof(versus), "%d / %d", r.worse_than_none, r.better_than_none);
  }
  if (std::isfinite(r.median_min_ttc)) std::snprintf(ttc, sizeof(ttc), "%.2f", r.median_min_ttc);
  std::string warned = WarningText(r);
  if (warned == "-") warned = "–";
  if (r.ap50) std::snprintf(ap, sizeof(ap), "%.3f", *r.ap50);
  if (r.open_ap50) std::snprintf(open_ap, sizeof(open_ap), "%.3f", *r.open_ap50);
  std::snprintf(line, sizeof(line),
                "| %s | %d | %d/%d %.2f [%.2f, %.2f] | %.1f | %s | %s | %.2f | %s | %s | %s |\n",
                r.source.c_str(), r.episodes, r.collisions.k, r.collisions.n, r.collisions.value,
                r.collisions.low, r.collisions.high, r.mean_score, ttc, warned.c_str(),
                r.hard_brakes_per_episode, versus, ap, open_ap);
  return line;
}

}  // namespace

std::string DriveSweepResult::Markdown() const {
  std::ostringstream out;
  for (std::size_t i = 0; i < cells.size(); ++i) {
    const DriveJob& job = cells[i].job;
    if (i == 0 || !SameChannel(cells[i - 1].job, job)) {
      out << (i == 0 ? "" : "\n") << "## " << job.stem
          << (job.attack_name.empty() ? "" : ", attack " + job.attack_name) << ", σ "
          << NumberName(job.noise) << ", delay " << DelayText(job) << "\n\n"
          << "Collision rate with its Wilson 95 % interval; score 100 × route completion × "
             "0.6^collisions × 0.95^hard brakes; min TTC the median over episodes; tracked@m the "
             "median box distance when a track first lay on the conflicting actor (the "
             "warning), (k-) episodes never warned; against none paired by seed\n\n"
          << "| source | episodes | collisions [Wilson 95 %] | score | min TTC s | tracked@m | "
             "hard brakes / episode | crashed where none did not / safe where none crashed | "
             "closed-loop AP@0.5 | open-loop AP@0.5 |\n|---|---:|---|---:|---:|---:|---:|---|---|"
             "---|\n";
    }
    out << MarkdownRow(cells[i].row);
  }
  if (!cells.empty()) out << "\n";
  out << UnfinishedMarkdown(failed, missing);
  return out.str();
}

}  // namespace codiff::pipeline::drive
