#pragma once
// What the two kinds of sweep file share (perception jobs, sweep.h; closed-loop drive jobs,
// pipeline/drive/drive_sweep.h): the checks of their axes and names, and their job files' common
// part (the format, the sweep's fingerprint, the job's name and a digest of each file it read),
// which resume checks before it skips a finished job.

#include <algorithm>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "sim/attacker.h"
#include "sim/base/error.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

/// @throws codiff::Error "<source>: field '<field>': expected a non-empty list", or "...: X is
/// listed twice".
template <typename T>
void RequireDistinct(const std::vector<T>& values, const std::string& source, const char* field) {
  if (values.empty()) throw MakeError(source, ": field '", field, "': expected a non-empty list");
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (std::count(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(i), values[i]) >
        0) {
      std::ostringstream v;
      v << values[i];
      throw MakeError(source, ": field '", field, "': ", v.str(), " is listed twice");
    }
  }
}

/// 1-64 of [A-Za-z0-9_.-], not "." or "..": a name that can name a job's file.
bool IsFileNameWord(const std::string& name);

/// A number as a job's name writes it ("%g": 100, 0.2).
std::string NumberName(double value);

/// `scenario` with `attackers` added to its channel, validated as a run would validate it: an
/// attacker on an agent the scenario lacks is refused before any job runs.
/// @throws codiff::Error "<what> on scenario STEM: <why>".
void CheckAttackersOn(sim::Scenario scenario, const std::vector<sim::AttackerConfig>& attackers,
                      const std::string& what);

/// [{"file": F, "fnv1a64": its digest now}, ...]: what a job file records of the files it read.
nlohmann::ordered_json InputDigests(const std::vector<std::string>& files);

/// The job file at `path`, checked to be job `name` of the sweep whose fingerprint is
/// `fingerprint`, in `format`, with every file it read unchanged since; nullopt, said on stderr,
/// when it is not JSON at all (a file cut short holds no result: its job counts as not run).
/// @throws codiff::Error for another sweep's or another version's file or a changed input.
std::optional<nlohmann::json> ReadCheckedJobFile(const std::string& path,
                                                 const std::string& fingerprint,
                                                 const std::string& name, int format);

/// A merge's JSON: the sweep's fingerprint, the job time, its results under `key`, then the jobs
/// that failed (with their errors) and those not run, each as `job_json` writes a job.
template <class Job, class JobJson>
std::string MergedJson(const std::string& fingerprint, double job_seconds, const char* key,
                       nlohmann::ordered_json results,
                       const std::vector<std::pair<Job, std::string>>& failed,
                       const std::vector<Job>& missing, const JobJson& job_json) {
  nlohmann::ordered_json failed_json = nlohmann::ordered_json::array(),
                         missing_json = nlohmann::ordered_json::array();
  for (const auto& [job, error] : failed) {
    nlohmann::ordered_json j = job_json(job);
    j["error"] = error;
    failed_json.push_back(j);
  }
  for (const Job& job : missing) missing_json.push_back(job_json(job));
  return nlohmann::ordered_json{{"sweep", fingerprint},
                                {"job_seconds", job_seconds},
                                {key, std::move(results)},
                                {"failed", failed_json},
                                {"missing", missing_json}}
             .dump(2) +
         "\n";
}

/// A merge's Markdown section on the jobs without results ("" when every job has one).
template <class Job>
std::string UnfinishedMarkdown(const std::vector<std::pair<Job, std::string>>& failed,
                               const std::vector<Job>& missing) {
  if (failed.empty() && missing.empty()) return "";
  std::string out = "## Jobs without results\n\n";
  for (const auto& [job, error] : failed) out += "- " + job.name + " failed: " + error + "\n";
  for (const Job& job : missing) out += "- " + job.name + ": not run\n";
  return out + "\n";
}

/// The error a job's error file records, or nullopt when there is no such file (not run yet).
std::optional<std::string> RecordedJobError(const std::string& error_path);

}  // namespace codiff::pipeline
