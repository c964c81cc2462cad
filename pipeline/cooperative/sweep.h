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
// terms, codiff's sampler, attackers on the channel.
//
//
//   const SweepConfig sweep = ReadSweepConfig(text, "s.yaml");
//   for (const SweepJob& job : JobsOfRank(ExpandJobs(sweep), rank, ranks)) ... write job file
//   SweepResult all = MergeSweep(sweep, ExpandJobs(sweep), out_dir);  // after every rank's jobs
//
// Under mpirun rank r of K runs jobs r, r + K, ...; a file is written by the one rank that owns
// its job (jobs/) or by rank 0 (the merged outputs), never by two.

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "pipeline/cooperative/runner.h"
#include "pipeline/cooperative/tally.h"
#include "sim/attacker.h"
#include "sim/config_io.h"

namespace codiff::pipeline {

/// One entry of a sweep's `variants` axis: what its jobs change beyond the episode, such as a PCM
/// threshold, codiff's sampler, an attacker or a link bandwidth on the channel (the paper's
// ablations and the testbed's own). Unset
/// fields keep the scenario's and the weights' own settings.
struct SweepVariant {
  std::string name;             ///< required: [A-Za-z0-9_.-]+, names its jobs' files and its groups
  double tau1 = -1;             ///< PCM's τ1 (-1: the default)
  double tau2 = -1;             ///< PCM's τ2, m (-1: the default)
  std::string similarity;       ///< PCM's terms: both | edge | distance | nearest ("": both)
  std::string edge_similarity;  ///< PCM's edge form: vector | pose ("": vector)
  int min_matches = -1;         ///< PCM's and RoCo's fewest matched objects (-1: the default)
  std::string tcm_sampler;      ///< codiff's sampler: ddim | ddpm ("": the weights')
  int tcm_steps = -1;           ///< codiff's sampling steps (-1: the weights')
  int tcm_start = -1;           ///< codiff's t_start (-1: the weights')
  std::string feature_frame;    ///< where senders encode their maps: ego | sender ("": ego)
  double link_mbps = -1;        ///< the channel's link, Mbit/s (-1: the scenario's; 0: none)
  std::vector<sim::AttackerConfig> attackers;  ///< added to each scenario's channel
  /// method -> weights, over the sweep's fusion_weights (a TCM fine-tuned per condition mode)
  std::map<std::string, std::string> fusion_weights;
  template <class A>
  void Serialize(A* a) {
    a->Visit("name", &name, config::Presence::kRequired);
    a->Visit("tau1", &tau1);
    a->Visit("tau2", &tau2);
    a->Visit("similarity", &similarity);
    a->Visit("edge_similarity", &edge_similarity);
    a->Visit("min_matches", &min_matches);
    a->Visit("tcm_sampler", &tcm_sampler);
    a->Visit("tcm_steps", &tcm_steps);
    a->Visit("tcm_start", &tcm_start);
    a->Visit("feature_frame", &feature_frame);
    a->Visit("link_mbps", &link_mbps);
    a->Visit("attackers", &attackers);
    a->Visit("fusion_weights", &fusion_weights);
  }
};

struct SweepConfig {
  std::vector<std::string> scenarios;        ///< scenario YAML paths (relative: to the working dir)
  std::vector<std::int64_t> seeds;           ///< one episode per seed
  std::vector<double> noise{0.0, 0.2, 0.4};  ///< σt (m) = σr (degrees)
  std::vector<double> delays_ms{0.0};        ///< fixed delay of every message
  std::vector<std::string> methods{"none", "late", "early"};
  std::vector<std::string> aligners{"none", "pcm"};
  int frames = 100;     ///< ticks per episode
  int scan_every = 5;   ///< evaluate every N-th tick
  int threads = 1;      ///< libtorch threads per job: fixed, so results do not depend on ranks
  std::string weights;  ///< detector weights ("": the shipped ones)
  std::map<std::string, std::string> fusion_weights;  ///< method -> weights ("": shipped)
  std::string defence;                                ///< DefenceConfig::policy ("": the default)
  std::vector<SweepVariant> variants;                 ///< empty: one, with nothing changed
  template <class A>
  void Serialize(A* a) {
    a->Visit("scenarios", &scenarios);
    a->Visit("seeds", &seeds);
    a->Visit("noise", &noise);
    a->Visit("delays_ms", &delays_ms);
    a->Visit("methods", &methods);
    a->Visit("aligners", &aligners);
    a->Visit("frames", &frames);
    a->Visit("scan_every", &scan_every);
    a->Visit("threads", &threads);
    a->Visit("weights", &weights);
    a->Visit("fusion_weights", &fusion_weights);
    a->Visit("defence", &defence);
    a->Visit("variants", &variants);
  }
};

/// Reads a sweep file strictly (unknown keys are errors) and checks every axis: non-empty, no
/// repeats, known methods and aligners, readable scenarios with distinct names, delays shorter
/// than the run, variants with distinct names and valid settings (attackers on each scenario).
/// @throws codiff::Error naming `source` and the field, before any job runs.
SweepConfig ReadSweepConfig(const std::string& text, const std::string& source);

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

/// The jobs rank `rank` of `ranks` runs: indices rank, rank + ranks, ...
/// @throws codiff::Error unless 0 <= rank < ranks.
std::vector<SweepJob> JobsOfRank(const std::vector<SweepJob>& jobs, int rank, int ranks);

/// What one finished job hands the merge.
struct JobResult {
  CooperativeTally tally;
  BevRange range;  ///< where it was evaluated (the detector's grid)
  std::string description;
  std::vector<std::pair<std::string, std::string>> settings;
  double seconds = 0;
};

std::string JobFile(const std::string& out_dir, const SweepJob& job);       ///< jobs/NAME.json
std::string JobErrorFile(const std::string& out_dir, const SweepJob& job);  ///< .error.json

/// Writes a job's result atomically (any earlier error file of the job is removed).
void WriteJobResult(const std::string& out_dir, const SweepConfig& sweep, const SweepJob& job,
                    const JobResult& result);
void WriteJobError(const std::string& out_dir, const SweepConfig& sweep, const SweepJob& job,
                   const std::string& error);

/// Whether the job has finished: its result file exists and was written by this sweep.
/// @throws codiff::Error if the file belongs to another sweep or is unreadable (resuming would
/// mix two sweeps' results).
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
/// Failed and missing jobs are listed, not pooled. @throws codiff::Error on unreadable files.
SweepResult MergeSweep(const SweepConfig& sweep, const std::vector<SweepJob>& jobs,
                       const std::string& out_dir);

}  // namespace codiff::pipeline
