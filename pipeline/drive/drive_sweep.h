#pragma once
// A drive sweep: the cells of a closed-loop study (drive_study.h) as the jobs of `codiff sweep`,
// serially or under mpirun, resumable.
//
// A sweep file whose top level is `drive` describes closed-loop jobs: scenes with drive.typology,
// seeds, perception sources and the channel axes `codiff drive` takes (noise, delays, attackers).
// One job is one cell, scene x attack x delay x noise x source, over every seed: RunDriveStudy
// with that one source, exactly as `codiff drive --sources SOURCE` runs it, its result the JSON
// `codiff drive --out` writes plus the job's keys (format, sweep, job, inputs, seconds) that
// resume checks. The merge pools nothing across cells: it reads each cell's episodes back and
// pairs them by seed against the `none` (ego-only) cell of the same scene and channel, as
// MakeDriveReport pairs a study's sources.
//
//   drive:
//     scenes: [scenarios/drive/crossing.yaml]
//     seeds: [11, 12, 13]
//     sources: [truth-all, none, late/pcm]
//     noise: [0, 0.2]
//     delays_ms: [0, 100]
//     attacks: [{name: honest}, {name: ghost, attackers: [{agents: [1], kind: ghost}]}]
//     frames: 120

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/cooperative/defence.h"
#include "pipeline/drive/drive_study.h"
#include "pipeline/drive/report.h"
#include "sim/attacker.h"
#include "sim/base/config_io.h"

namespace codiff::pipeline::drive {

/// One entry of the `attacks` axis: a name and the attackers it adds to every scene's channel.
struct DriveAttack {
  std::string name;  ///< required: [A-Za-z0-9_.-]+, names its jobs' files and its cells
  std::vector<sim::AttackerConfig> attackers;
  template <class A>
  void Serialize(A* a) {
    a->Visit("name", &name, config::Presence::kRequired);
    a->Visit("attackers", &attackers);
  }
};

struct DriveSweepConfig {
  std::vector<std::string> scenes;  ///< scene YAML paths with drive.typology
  std::vector<std::int64_t> seeds;  ///< one episode per seed in every cell
  std::vector<std::string> sources = DriveStudySpec{}.sources;  ///< as `codiff drive --sources`
  std::vector<double> noise{0.0};                               ///< pose noise levels (--noise)
  std::vector<double> delays_ms;     ///< fixed delays (--delay); empty: the scene's own
  std::vector<DriveAttack> attacks;  ///< empty: none, the channel as the scene has it
  std::optional<int> frames;         ///< ticks per episode at most (unset: the scene's)
  int threads = 1;                   ///< libtorch threads per job (codiff drive's: 2)
  std::string weights;               ///< the detector's ("": the shipped ones)
  std::map<std::string, std::string> fusion_weights;  ///< feature method -> weights
  DefenceConfig defence;                              ///< as a sweep's or a run spec's
  bool open_loop = false;  ///< also each method's open-loop AP (codiff drive --open-loop)
  template <class A>
  void Serialize(A* a) {
    a->Visit("scenes", &scenes);
    a->Visit("seeds", &seeds);
    a->Visit("sources", &sources);
    a->Visit("noise", &noise);
    a->Visit("delays_ms", &delays_ms);
    a->Visit("attacks", &attacks);
    a->Visit("frames", &frames);
    a->Visit("threads", &threads);
    a->Visit("weights", &weights);
    a->Visit("fusion_weights", &fusion_weights);
    a->Visit("defence", &defence);
    a->Visit("open_loop", &open_loop);
  }
};

/// Whether the sweep file `text` describes drive jobs: its top level has the key `drive`.
/// @throws codiff::Error on malformed YAML, naming `source`.
bool IsDriveSweep(const std::string& text, const std::string& source);

/// Reads a drive sweep file strictly (every key under `drive`, unknown keys are errors) and
/// checks every axis before any job runs: non-empty, no repeats, scenes that load and have
/// drive.typology, sources codiff drive knows, delays within the run, attackers valid on each
/// scene, the weights there. @throws codiff::Error naming `source` and the field.
DriveSweepConfig ReadDriveSweep(const std::string& text, const std::string& source);

/// Checks a drive sweep built in code as ReadDriveSweep checks a file (`source` names it).
void ValidateDriveSweep(const DriveSweepConfig& sweep, const std::string& source);

/// The sweep's settings as YAML: what a job file records to tell its sweep.
std::string DriveSweepFingerprint(const DriveSweepConfig& sweep);

struct DriveJob {
  int index = 0;
  std::string scene;            ///< as in the sweep file
  std::string stem;             ///< the scene file's name without directory and .yaml
  int attack = -1;              ///< index into DriveSweepConfig::attacks, -1 without attacks
  std::string attack_name;      ///< "" without attacks
  std::optional<double> delay;  ///< ms; unset: the scene's own
  double noise = 0;
  std::string source;  ///< PerceptionSource::Name(): "truth-all", "none", "late/pcm"
  /// STEM[_ATTACK][_dDELAY]_nNOISE_SOURCE (its '/' as '+'): its file's name.
  std::string name;
};

/// Scene-major, then attack, delay, noise and source, each in the file's order.
/// @throws codiff::Error if two cells would share a file name.
std::vector<DriveJob> ExpandDriveJobs(const DriveSweepConfig& sweep);

/// The study a job runs: its scene, every seed, its one source and its channel.
DriveStudySpec DriveJobSpec(const DriveSweepConfig& sweep, const DriveJob& job);

/// How errors name a job's settings: as fields of the sweep file `source` (the sources for the
/// methods and aligners, the job's attack for the attackers).
SpecSource DriveJobWhere(const std::string& source, const DriveJob& job);

std::string DriveJobFile(const std::string& out_dir, const DriveJob& job);  ///< jobs/NAME.json
std::string DriveJobErrorFile(const std::string& out_dir, const DriveJob& job);

/// Writes the job's report (DriveReport::Json's keys, then the job's) atomically and removes an
/// earlier error file of the job.
void WriteDriveJobResult(const std::string& out_dir, const DriveSweepConfig& sweep,
                         const DriveJob& job, const DriveReport& report, double seconds);
void WriteDriveJobError(const std::string& out_dir, const DriveSweepConfig& sweep,
                        const DriveJob& job, const std::string& error);

/// Whether the job's result file exists and belongs to this sweep, from its files as they are
/// now (as JobFinished, sweep.h). @throws codiff::Error as JobFinished.
bool DriveJobFinished(const std::string& out_dir, const DriveSweepConfig& sweep,
                      const DriveJob& job);

struct DriveCell {
  DriveJob job;
  /// The cell's row over its seeds, its collisions paired by seed against the `none` cell of
  /// the same scene and channel when the sweep has one (worse/better -1 otherwise).
  DriveRow row;
  std::vector<EpisodeResult> episodes;  ///< the job file's, without closed-loop frames
  std::string description;              ///< the job's report's
};

struct DriveSweepResult {
  std::vector<DriveCell> cells;                          ///< in the jobs' order
  std::vector<std::pair<DriveJob, std::string>> failed;  ///< with its error
  std::vector<DriveJob> missing;                         ///< neither result nor error
  double job_seconds = 0;                                ///< summed over finished jobs
  std::string Json(const DriveSweepConfig& sweep) const;
  /// One row per cell, no timing (the same bytes however the jobs were spread over ranks).
  std::string Csv() const;
  /// A table per scene x attack x delay x noise, a row per source.
  std::string Markdown() const;
};

/// Reads every job's file from `out_dir`; failed and missing jobs are listed.
/// @throws codiff::Error on job files it would refuse (DriveJobFinished).
DriveSweepResult MergeDriveSweep(const DriveSweepConfig& sweep, const std::vector<DriveJob>& jobs,
                                 const std::string& out_dir);

}  // namespace codiff::pipeline::drive
