#pragma once
// A sweep: scenarios x variants x seeds x noise levels x delays x methods x aligners, as jobs.
//
// A job is one (scenario, variant, delay, seed): one simulated episode, perceived once, over which
// every method, aligner and noise level of the sweep is scored (the runner shares the simulation,
// the LiDAR and each agent's detector pass between them, so splitting those axes into jobs would
// repeat the expensive part). Each job writes its own file, jobs/NAME.json, holding its
// CooperativeTally (or jobs/NAME.error.json with the error); merging pools the jobs of each
// (scenario, variant, delay) over their seeds into one report with episode-bootstrap intervals.
// A variant (SweepVariant) changes settings the runner fixes per episode: PCM's thresholds and
// terms, codiff's sampler, attackers on the channel: any setting of a run spec.
//
//   const SweepConfig sweep = ReadSweepConfig(text, "s.yaml");
//   for (const SweepJob& job : JobsOfRank(ExpandJobs(sweep), rank, ranks)) ... write job file
//   SweepResult all = MergeSweep(sweep, ExpandJobs(sweep), out_dir);  // after every rank's jobs
//
// Under mpirun rank r of K runs jobs r, r + K, ...; a file is written by the one rank that owns
// its job (jobs/) or by rank 0 (the merged outputs), never by two.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "pipeline/cooperative/runner.h"
#include "pipeline/cooperative/tally.h"
#include "pipeline/run/run_spec.h"
#include "sim/base/config_io.h"

namespace codiff::pipeline {

/// One entry of a sweep's `variants` axis: a name and what its jobs change, as any settings of a
/// run spec (RunSpec::VisitSettings: a PCM threshold, codiff's sampler, an attacker or a link on
/// the channel, another TCM's weights, ...) read over the sweep's own: a partial spec merged
/// onto its base.
struct SweepVariant {
  std::string name;  ///< required: [A-Za-z0-9_.-]+, names its jobs' files and its groups
  RunSpec spec;      ///< the sweep's settings with the variant's over them
  template <class A>
  void Serialize(A* a) {
    a->Visit("name", &name, config::Presence::kRequired);
    spec.VisitSettings(a);
  }
};

struct SweepConfig {
  std::vector<std::string> scenarios;  ///< scenario YAML paths (relative: to the working dir)
  std::vector<std::int64_t> seeds;     ///< one episode per seed
  std::vector<double> delays_ms{0.0};  ///< fixed delay of every message
  /// Every job's settings before its scenario, seed, delay and variant: the run's defaults but
  /// 100 frames, every 5th evaluated, one libtorch thread per job (so that results do not depend
  /// on how many ranks share the machine).
  RunSpec base = Defaults();
  std::vector<SweepVariant> variants;  ///< empty: one, with nothing changed
  template <class A>
  void Serialize(A* a) {
    a->Visit("scenarios", &scenarios);
    a->Visit("seeds", &seeds);
    a->Visit("delays_ms", &delays_ms);
    base.VisitSettings(a);
    a->Visit("variants", &variants);
  }
  static RunSpec Defaults();
};

/// Reads a sweep file strictly (unknown keys are errors), each variant over the sweep's settings,
/// and checks every axis: non-empty, no repeats, readable scenarios with distinct names, delays
/// shorter than the run, variants with distinct names, and every spec a job would run as
/// RunSpec::Validate checks it (attackers on each scenario).
/// With `resolve`, every path the file names (scenarios, weights) is read through it first (a
/// shipped study file names the shipped scenarios and weights wherever codiff runs from).
/// @throws codiff::Error naming `source` and the field, before any job runs.
SweepConfig ReadSweepConfig(
    const std::string& text, const std::string& source,
    const std::function<std::string(const std::string&)>& resolve = nullptr);

/// Checks a sweep built in code as ReadSweepConfig checks a file (`source` names it).
void ValidateSweep(const SweepConfig& sweep, const std::string& source);

/// The scenario file's name without directory and extension: what names its jobs and groups.
std::string ScenarioStem(const std::string& path);

/// The sweep's effective settings as YAML: what a job file records to tell its sweep.
std::string SweepFingerprint(const SweepConfig& sweep);

struct SweepJob {
  int index = 0;
  std::string scenario;      ///< as in the sweep file
  std::string stem;          ///< the scenario file's name without directory and .yaml
  int variant = -1;          ///< index into SweepConfig::variants, -1 when it has none
  std::string variant_name;  ///< "" when the sweep has no variants
  double delay_ms = 0;
  std::int64_t seed = 0;
  std::string name;  ///< STEM[_VARIANT]_dDELAY_sSEED: its file's name
};

/// Scenario-major, then variant, then delay, then seed.
std::vector<SweepJob> ExpandJobs(const SweepConfig& sweep);

/// The spec a job runs: its variant's (or the sweep's) settings, with its scenario, its seed as
/// a named episode (the merge pools episodes) and its delay.
RunSpec JobSpec(const SweepConfig& sweep, const SweepJob& job);

/// Which of `count` jobs rank `rank` of `ranks` runs: indices rank, rank + ranks, ... (every kind
/// of sweep job is spread so).
/// @throws codiff::Error unless 0 <= rank < ranks.
std::vector<std::size_t> IndicesOfRank(std::size_t count, int rank, int ranks);

/// The jobs rank `rank` of `ranks` runs: IndicesOfRank's.
std::vector<SweepJob> JobsOfRank(const std::vector<SweepJob>& jobs, int rank, int ranks);

/// What one finished job hands the merge.
struct JobResult {
  CooperativeTally tally;
  BevRange range;  ///< where it was evaluated (the detector's grid)
  std::string description;
  std::vector<std::pair<std::string, std::string>> settings;
  double seconds = 0;
  /// The files it read (RunOutcome::files): its file records a digest of each, and resume
  /// refuses the job once one of them has changed.
  std::vector<std::string> inputs;
};

std::string JobFile(const std::string& out_dir, const SweepJob& job);       ///< jobs/NAME.json
std::string JobErrorFile(const std::string& out_dir, const SweepJob& job);  ///< .error.json

/// Writes a job's result atomically (any earlier error file of the job is removed).
void WriteJobResult(const std::string& out_dir, const SweepConfig& sweep, const SweepJob& job,
                    const JobResult& result);
void WriteJobError(const std::string& out_dir, const SweepConfig& sweep, const SweepJob& job,
                   const std::string& error);

/// Whether the job has finished: its result file exists and was written by this sweep, from the
/// files it reads as they are now. A result file that is not JSON (cut short) is no result: false,
/// with a line on stderr naming it.
/// @throws codiff::Error if the file belongs to another sweep or names a scenario or weights file
/// that has changed since (resuming would mix two sweeps' results), or is JSON but no job file.
bool JobFinished(const std::string& out_dir, const SweepConfig& sweep, const SweepJob& job);

struct SweepGroup {
  std::string scenario;
  std::string variant;  ///< its name, "" without variants
  double delay_ms = 0;
  CooperativeReport report;  ///< pooled over the group's finished seeds
  std::vector<std::int64_t> seeds;
  CooperativeTally tally;  ///< the pooled tally: for comparisons the report does not hold
  EvalOptions options;     ///< the report's
};

struct SweepResult {
  std::vector<SweepGroup> groups;  ///< (scenario, variant, delay) in the sweep's order
  std::vector<std::pair<SweepJob, std::string>> failed;  ///< with its error
  std::vector<SweepJob> missing;                         ///< neither result nor error
  double job_seconds = 0;                                ///< summed over finished jobs
  std::string Json(const SweepConfig& sweep) const;
  /// One row per group x cell: AP and intervals, no timing (identical for a seed however the jobs
  /// were spread over ranks).
  std::string Csv() const;
  std::string Markdown() const;
};

/// Reads every job's file from `out_dir` and pools each (scenario, variant, delay) over its seeds.
/// Failed and missing jobs are listed, not pooled (a result file cut short counts as missing, as
/// JobFinished says). @throws codiff::Error on job files it would refuse.
SweepResult MergeSweep(const SweepConfig& sweep, const std::vector<SweepJob>& jobs,
                       const std::string& out_dir);

}  // namespace codiff::pipeline
