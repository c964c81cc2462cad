// Sweeps: the file, the jobs, their files and the merge.
#include "pipeline/run/sweep.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <thread>
#include <tuple>

#include "pipeline/calib/aligner.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/run/sweep_support.h"
#include "pipeline/tcm/tcm_config.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

namespace fs = std::filesystem;
using nlohmann::json;
using nlohmann::ordered_json;

namespace {

ordered_json JobJson(const SweepJob& job) {
  return {{"name", job.name},
          {"scenario", job.scenario},
          {"variant", job.variant_name},
          {"delay_ms", job.delay_ms},
          {"seed", job.seed}};
}

// Each scenario loaded once, under a name no other scenario of the sweep has (job files are named
// by it).
std::vector<sim::Scenario> LoadScenarios(const SweepConfig& s, const std::string& source) {
  std::set<std::string> stems;
  std::vector<sim::Scenario> scenarios;
  for (const std::string& path : s.scenarios) {
    try {
      scenarios.push_back(sim::LoadScenario(path));
    } catch (const Error& e) {
      throw MakeError(source, ": field 'scenarios': ", e.what());
    }
    if (!stems.insert(ScenarioStem(path)).second) {
      throw MakeError(source, ": field 'scenarios': two scenarios named '", ScenarioStem(path),
                      "' (job files are named by scenario)");
    }
  }
  return scenarios;
}

// What of a spec only its scenario can check: the attackers on it, the delays within its run.
void ValidateOnScenarios(const RunSpec& spec, const std::vector<sim::Scenario>& scenarios,
                         const std::vector<double>& delays_ms, const SpecSource& where) {
  for (const sim::Scenario& scenario : scenarios) {
    const int frames = spec.frames.value_or(scenario.frames);
    for (const double d : delays_ms) {
      if (!(d >= 0)) {
        throw MakeError(where.field_prefix, "'delays_ms': expected delays >= 0, got ", d);
      }
      CheckDelayShorterThanRun(d, frames, where.field_prefix + "'delays_ms'");
    }
    if (!spec.attackers.empty()) CheckAttackersOn(scenario, spec.attackers, where("attackers"));
  }
}

}  // namespace

bool IsFileNameWord(const std::string& name) {
  if (name.empty() || name.size() > 64) return false;
  for (const char c : name) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '-' && c != '.') {
      return false;
    }
  }
  return name != "." && name != "..";
}

std::string NumberName(double value) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g", value);
  return text;
}

std::string ScenarioStem(const std::string& path) { return fs::path(path).stem().string(); }

void CheckAttackersOn(sim::Scenario scenario, const std::vector<sim::AttackerConfig>& attackers,
                      const std::string& what) {
  for (const sim::AttackerConfig& a : attackers) scenario.channel.attackers.push_back(a);
  try {
    sim::Validate(scenario);
  } catch (const Error& e) {
    throw MakeError(what, " on scenario ", ScenarioStem(scenario.source_file), ": ", e.what());
  }
}

RunSpec SweepConfig::Defaults() {
  RunSpec spec;
  spec.frames = 100;
  spec.scan_every = 5;
  spec.threads = 1;
  return spec;
}

void ValidateSweep(const SweepConfig& s, const std::string& source) {
  RequireDistinct(s.scenarios, source, "scenarios");
  RequireDistinct(s.seeds, source, "seeds");
  RequireDistinct(s.delays_ms, source, "delays_ms");
  CheckSeeds(s.seeds, SpecSource::Yaml(source)("seeds"));  // repeats: RequireDistinct's words
  s.base.Validate(SpecSource::Yaml(source));
  for (std::size_t i = 0; i < s.variants.size(); ++i) {
    const std::string field = "variants[" + std::to_string(i) + "]";
    const std::string& name = s.variants[i].name;
    if (!IsFileNameWord(name)) {
      throw MakeError(source, ": field '", field, ".name': expected 1-64 of [A-Za-z0-9_.-], got '",
                      name, "'");
    }
    for (std::size_t k = 0; k < i; ++k) {
      if (s.variants[k].name == name) {
        throw MakeError(source, ": field '", field, ".name': '", name, "' is listed twice");
      }
    }
    s.variants[i].spec.Validate(SpecSource::Yaml(source, field));
  }
  const std::vector<sim::Scenario> scenarios = LoadScenarios(s, source);
  ValidateOnScenarios(s.base, scenarios, s.delays_ms, SpecSource::Yaml(source));
  for (std::size_t i = 0; i < s.variants.size(); ++i) {
    ValidateOnScenarios(s.variants[i].spec, scenarios, s.delays_ms,
                        SpecSource::Yaml(source, "variants[" + std::to_string(i) + "]"));
  }
}

// Each variant is read twice: once with the sweep (its keys checked), then over the sweep's own
// settings, which it changes where it says.
SweepConfig ReadSweepConfig(const std::string& text, const std::string& source,
                            const std::function<std::string(const std::string&)>& resolve) {
  const YAML::Node root = config::ParseYaml(text, source);
  SweepConfig s;
  if (root && !root.IsNull()) config::YamlReader::ReadStruct(root, source, "", &s);
  for (std::size_t i = 0; i < s.variants.size(); ++i) {
    SweepVariant over_base;
    over_base.spec = s.base;
    config::YamlReader::ReadStruct(root["variants"][i], source,
                                   "variants[" + std::to_string(i) + "]", &over_base);
    s.variants[i] = std::move(over_base);
  }
  if (resolve) {
    const auto paths = [&resolve](RunSpec* spec) {
      for (std::string* file : {&spec->models.detector, &spec->models.early}) {
        if (!file->empty()) *file = resolve(*file);
      }
      for (auto& [method, file] : spec->models.fusion) file = resolve(file);
    };
    for (std::string& scenario : s.scenarios) scenario = resolve(scenario);
    paths(&s.base);
    for (SweepVariant& v : s.variants) paths(&v.spec);
  }
  ValidateSweep(s, source);
  return s;
}

RunSpec JobSpec(const SweepConfig& sweep, const SweepJob& job) {
  RunSpec spec =
      job.variant >= 0 ? sweep.variants[static_cast<std::size_t>(job.variant)].spec : sweep.base;
  spec.scenario = job.scenario;
  spec.seeds = {job.seed};  // a named episode: the merge pools episodes
  spec.delay_ms = job.delay_ms;
  return spec;
}

// The job files' format. 2: a tally's pose errors and defence counts per cell (per aligner and
// noise level before), the defence judging delayed messages at their capture tick. 3: variants
// may set min_matches (so the fingerprint of every sweep changed). 4: a variant is a partial run
// spec, and the fingerprint holds each variant's whole spec. 5: "inputs", a digest of each file
// the job read (its scenario, its weights), since the fingerprint names files and not what they
// hold: resume refuses a job whose files have changed since.
constexpr int kJobFormat = 5;

std::string SweepFingerprint(const SweepConfig& sweep) {
  return config::YamlWriter::WriteStruct(sweep);
}

std::vector<SweepJob> ExpandJobs(const SweepConfig& sweep) {
  std::vector<SweepJob> jobs;
  const int variants = std::max<int>(1, static_cast<int>(sweep.variants.size()));
  for (const std::string& scenario : sweep.scenarios) {
    for (int v = 0; v < variants; ++v) {
      for (const double delay : sweep.delays_ms) {
        for (const std::int64_t seed : sweep.seeds) {
          SweepJob job;
          job.index = static_cast<int>(jobs.size());
          job.scenario = scenario, job.stem = ScenarioStem(scenario);
          if (!sweep.variants.empty()) job.variant = v, job.variant_name = sweep.variants[v].name;
          job.delay_ms = delay, job.seed = seed;
          job.name = job.stem + (job.variant_name.empty() ? "" : "_" + job.variant_name) + "_d" +
                     NumberName(delay) + "_s" + std::to_string(seed);
          jobs.push_back(job);
        }
      }
    }
  }
  return jobs;
}

std::vector<std::size_t> IndicesOfRank(std::size_t count, int rank, int ranks) {
  if (ranks < 1 || rank < 0 || rank >= ranks) {
    throw MakeError("sweep: rank ", rank, " of ", ranks, ": expected 0 <= rank < ranks");
  }
  std::vector<std::size_t> mine;
  for (std::size_t i = static_cast<std::size_t>(rank); i < count;
       i += static_cast<std::size_t>(ranks)) {
    mine.push_back(i);
  }
  return mine;
}

std::vector<SweepJob> JobsOfRank(const std::vector<SweepJob>& jobs, int rank, int ranks) {
  std::vector<SweepJob> mine;
  for (const std::size_t i : IndicesOfRank(jobs.size(), rank, ranks)) mine.push_back(jobs[i]);
  return mine;
}

std::string JobFile(const std::string& out_dir, const SweepJob& job) {
  return (fs::path(out_dir) / "jobs" / (job.name + ".json")).string();
}

std::string JobErrorFile(const std::string& out_dir, const SweepJob& job) {
  return (fs::path(out_dir) / "jobs" / (job.name + ".error.json")).string();
}

void WriteJobResult(const std::string& out_dir, const SweepConfig& sweep, const SweepJob& job,
                    const JobResult& result) {
  fs::create_directories(fs::path(out_dir) / "jobs");
  ordered_json settings = ordered_json::array();
  for (const auto& [k, v] : result.settings) settings.push_back({k, v});
  const ordered_json j = {
      {"format", kJobFormat},
      {"sweep", SweepFingerprint(sweep)},
      {"job", JobJson(job)},
      {"description", result.description},
      {"settings", settings},
      {"range", {result.range.x_min, result.range.y_min, result.range.x_max, result.range.y_max}},
      {"seconds", result.seconds},
      {"inputs", InputDigests(result.inputs)},
      {"tally", json::parse(TallyJson(result.tally))}};
  WriteFileAtomically(JobFile(out_dir, job), j.dump() + "\n");
  std::error_code ignored;
  fs::remove(JobErrorFile(out_dir, job), ignored);
}

void WriteJobError(const std::string& out_dir, const SweepConfig& sweep, const SweepJob& job,
                   const std::string& error) {
  fs::create_directories(fs::path(out_dir) / "jobs");
  const ordered_json j = {
      {"sweep", SweepFingerprint(sweep)}, {"job", JobJson(job)}, {"error", error}};
  WriteFileAtomically(JobErrorFile(out_dir, job), j.dump(2) + "\n");
}

namespace {

// Each file the job read, as it is now, against the digest its job file recorded: a scenario or
// weights file changed since would pool results of the old and the new file as one sweep's.
void CheckInputs(const json& j, const std::string& path) {
  const std::string folder = fs::path(path).parent_path().parent_path().string();
  try {
    for (const json& input : j.at("inputs")) {
      const std::string file = input.at("file").get<std::string>();
      const std::string then = input.at("fnv1a64").get<std::string>();
      std::string now;
      try {
        now = Fnv1aHex(ReadFileOrThrow(file));
      } catch (const Error&) {
      }  // "" below: the file is gone
      if (now == then) continue;
      throw MakeError(path, ": its job read ", file,
                      now.empty()
                          ? ", which can no longer be read"
                          : ", which has changed since (fnv1a64 " + then + ", now " + now + ")",
                      "; resuming would mix results of two versions of it: restore it, or start "
                      "the sweep fresh with another --out or after removing ",
                      folder);
    }
  } catch (const json::exception& e) {
    throw MakeError(path, ": malformed job file ('inputs': ", e.what(), ")");
  }
}

}  // namespace

ordered_json InputDigests(const std::vector<std::string>& files) {
  ordered_json inputs = ordered_json::array();
  for (const std::string& file : files) {
    inputs.push_back({{"file", file}, {"fnv1a64", Fnv1aHex(ReadFileOrThrow(file))}});
  }
  return inputs;
}

// A file cut short (a kill or a full disk while it was copied) holds no result, so its job counts
// as not run (a resume runs it again) rather than stopping the sweep.
std::optional<json> ReadCheckedJobFile(const std::string& path, const std::string& fingerprint,
                                       const std::string& name, int format) {
  const std::string text = ReadFileOrThrow(path);
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    std::fprintf(stderr,
                 "codiff: %s: unreadable job file, cut short? (not JSON at byte %zu of %zu): its "
                 "job counts as not run\n",
                 path.c_str(), e.byte, text.size());
    return std::nullopt;
  }
  if (!j.is_object() || !j.contains("sweep") || !j["sweep"].is_string() || !j.contains("job")) {
    throw MakeError(path, ": not a job file of codiff sweep");
  }
  if (!j.contains("format") || j["format"] != format) {
    throw MakeError(path, ": a job file of another codiff version (this one writes format ", format,
                    "); give another --out or remove the folder");
  }
  if (j["sweep"].get<std::string>() != fingerprint || !j["job"].is_object() ||
      j["job"].value("name", "") != name) {
    throw MakeError(path, ": a job of another sweep; give another --out or remove the folder");
  }
  CheckInputs(j, path);
  return j;
}

std::optional<std::string> RecordedJobError(const std::string& error_path) {
  if (!fs::exists(error_path)) return std::nullopt;
  json e;
  try {
    e = json::parse(ReadFileOrThrow(error_path));
  } catch (const json::exception&) {
    e = json::object();
  }
  return e.is_object() ? e.value("error", "unreadable error file") : "unreadable error file";
}

namespace {

// The job file's JSON, checked to belong to `sweep` and `job` (ReadCheckedJobFile).
std::optional<json> ReadJobFile(const std::string& path, const SweepConfig& sweep,
                                const SweepJob& job) {
  return ReadCheckedJobFile(path, SweepFingerprint(sweep), job.name, kJobFormat);
}

}  // namespace

bool JobFinished(const std::string& out_dir, const SweepConfig& sweep, const SweepJob& job) {
  const std::string path = JobFile(out_dir, job);
  return fs::exists(path) && ReadJobFile(path, sweep, job).has_value();
}

namespace {

// What a group's report is made from, besides its tally.
struct PendingReport {
  std::string source;
  std::vector<std::pair<std::string, std::string>> settings;
};

// A job without a result file: failed (its error file says why) or not run yet.
void RecordUnfinished(const SweepJob& job, const std::string& out_dir, SweepResult* result) {
  const std::optional<std::string> error = RecordedJobError(JobErrorFile(out_dir, job));
  if (error) {
    result->failed.emplace_back(job, *error);
  } else {
    result->missing.push_back(job);
  }
}

// One group's finished jobs pooled into `group` (its tally, range and seeds); false when none
// has finished. The first job's settings and description make the report's.
bool PoolGroup(const SweepConfig& sweep, const std::vector<const SweepJob*>& jobs,
               const std::string& out_dir, SweepGroup* group, PendingReport* report,
               SweepResult* result) {
  std::optional<BevRange> range;
  std::string description;
  for (const SweepJob* job : jobs) {
    const std::string path = JobFile(out_dir, *job);
    const std::optional<json> read =
        fs::exists(path) ? ReadJobFile(path, sweep, *job) : std::nullopt;
    if (!read) {
      RecordUnfinished(*job, out_dir, result);
      continue;
    }
    const json& j = *read;
    try {
      const std::vector<double> r = j.at("range").get<std::vector<double>>();
      if (r.size() != 4) throw MakeError("expected 4 numbers");
      const BevRange here{r[0], r[1], r[2], r[3]};
      if (range && (range->x_min != here.x_min || range->y_min != here.y_min ||
                    range->x_max != here.x_max || range->y_max != here.y_max)) {
        throw MakeError("evaluated in another range than the group's other jobs");
      }
      range = here;
      group->tally.Merge(ReadTallyJson(j.at("tally").dump(), path), path);
      if (report->settings.empty()) {
        for (const json& kv : j.at("settings")) {
          report->settings.emplace_back(kv.at(0).get<std::string>(), kv.at(1).get<std::string>());
        }
        description = j.at("description").get<std::string>();
      }
      result->job_seconds += j.at("seconds").get<double>();
    } catch (const json::exception& e) {
      throw MakeError(path, ": malformed job file (", e.what(), ")");
    }
    group->seeds.push_back(job->seed);
  }
  if (group->seeds.empty()) return false;
  std::string seeds;
  for (const std::int64_t s : group->seeds) seeds += (seeds.empty() ? "" : ",") + std::to_string(s);
  for (auto& [k, v] : report->settings) {
    if (k == "seeds") v = seeds;
  }
  group->options.range = range;
  // The first job's description names its seed; the group's names them all.
  const std::size_t at = description.find("; ");
  report->source = "scenario " + ScenarioStem(group->scenario) +
                   (group->variant.empty() ? "" : " variant " + group->variant) + " seeds " +
                   seeds + (at == std::string::npos ? "" : description.substr(at));
  return true;
}

}  // namespace

SweepResult MergeSweep(const SweepConfig& sweep, const std::vector<SweepJob>& jobs,
                       const std::string& out_dir) {
  // The jobs of each (scenario, variant, delay), in expansion order.
  using GroupKey = std::tuple<std::string, std::string, double>;
  std::map<GroupKey, std::vector<const SweepJob*>> by_group;
  for (const SweepJob& job : jobs) {
    by_group[{job.scenario, job.variant_name, job.delay_ms}].push_back(&job);
  }
  std::vector<std::string> variants;
  for (const SweepVariant& v : sweep.variants) variants.push_back(v.name);
  if (variants.empty()) variants.emplace_back();
  SweepResult result;
  std::vector<PendingReport> pending;
  for (const std::string& scenario : sweep.scenarios) {
    for (const std::string& variant : variants) {
      for (const double delay : sweep.delays_ms) {
        const auto it = by_group.find({scenario, variant, delay});
        if (it == by_group.end()) continue;
        SweepGroup group;
        group.scenario = scenario, group.variant = variant, group.delay_ms = delay;
        PendingReport report;
        if (!PoolGroup(sweep, it->second, out_dir, &group, &report, &result)) continue;
        result.groups.push_back(std::move(group));
        pending.push_back(std::move(report));
      }
    }
  }
  // The reports' bootstrap intervals are most of a merge's time: the groups' in parallel, each
  // a pure function of its tally (the same numbers whatever the thread count).
  std::atomic<std::size_t> next{0};
  const auto work = [&] {
    for (std::size_t i = next++; i < result.groups.size(); i = next++) {
      SweepGroup& g = result.groups[i];
      g.report = MakeCooperativeReport(g.tally, g.options, pending[i].source, pending[i].settings);
    }
  };
  std::vector<std::thread> workers;
  const std::size_t threads = std::min<std::size_t>(
      std::max(1u, std::thread::hardware_concurrency()), result.groups.size());
  for (std::size_t t = 1; t < threads; ++t) workers.emplace_back(work);
  work();
  for (std::thread& w : workers) w.join();
  return result;
}

std::string SweepResult::Json(const SweepConfig& sweep) const {
  ordered_json groups_json = ordered_json::array();
  for (const SweepGroup& g : groups) {
    groups_json.push_back({{"scenario", g.scenario},
                           {"variant", g.variant},
                           {"delay_ms", g.delay_ms},
                           {"seeds", g.seeds},
                           {"report", ordered_json::parse(g.report.Json())}});
  }
  return MergedJson(SweepFingerprint(sweep), job_seconds, "groups", std::move(groups_json), failed,
                    missing, JobJson);
}

namespace {

// An AP's CSV fields, six decimals, with its interval's ends after it (`interval`), all empty
// without ground truth (the row's ground_truth 0 says why).
std::string ApFields(const std::optional<double>& ap, const ApInterval* interval = nullptr) {
  if (!ap) return interval != nullptr ? ",," : "";
  char text[96];
  if (interval == nullptr) {
    std::snprintf(text, sizeof(text), "%.6f", *ap);
  } else {
    std::snprintf(text, sizeof(text), "%.6f,%.6f,%.6f", *ap, interval->low, interval->high);
  }
  return text;
}

}  // namespace

std::string SweepResult::Csv() const {
  std::ostringstream out;
  out << "scenario,variant,delay_ms,method,aligner,noise,episodes,frames,ground_truth,ap30,ap50,"
         "ap50_low,ap50_high,ap70,ap70_low,ap70_high\n";
  char line[512];
  for (const SweepGroup& g : groups) {
    for (const CooperativeRow& r : g.report.rows) {
      std::snprintf(line, sizeof(line), "%s,%s,%g,%s,%s,%g,%d,%lld,%lld,%s,%s,%s\n",
                    ScenarioStem(g.scenario).c_str(), g.variant.c_str(), g.delay_ms,
                    r.method.c_str(), r.aligner.c_str(), r.noise, g.report.episodes,
                    static_cast<long long>(g.report.frames), static_cast<long long>(r.ground_truth),
                    ApFields(r.ap30).c_str(), ApFields(r.ap50, &r.ap50_interval).c_str(),
                    ApFields(r.ap70, &r.ap70_interval).c_str());
      out << line;
    }
  }
  return out.str();
}

std::string SweepResult::Markdown() const {
  std::ostringstream out;
  char line[512];
  for (const SweepGroup& g : groups) {
    out << "## " << ScenarioStem(g.scenario) << (g.variant.empty() ? "" : ", variant " + g.variant)
        << ", delay " << g.delay_ms << " ms\n\n"
        << g.report.source << ", " << g.report.frames << " frames, " << g.report.episodes
        << " episodes; AP with episode-bootstrap 95 % intervals\n\n"
        << "| method | aligner | noise | AP@0.5 | AP@0.7 |\n|---|---|---:|---|---|\n";
    for (const CooperativeRow& r : g.report.rows) {
      std::snprintf(line, sizeof(line), "| %s | %s | %.2f | %s | %s |\n", r.method.c_str(),
                    r.aligner.c_str(), r.noise,
                    FormatApWithInterval(r.ap50, r.ap50_interval).c_str(),
                    FormatApWithInterval(r.ap70, r.ap70_interval).c_str());
      out << line;
    }
    out << "\n";
  }
  out << UnfinishedMarkdown(failed, missing);
  return out.str();
}

}  // namespace codiff::pipeline
