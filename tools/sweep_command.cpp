// codiff sweep SWEEP.yaml --out DIR [--merge-only]
//   mpirun -n K codiff sweep SWEEP.yaml --out DIR
// Expands scenarios x variants x seeds x noise x delays x methods x aligners
// (pipeline/run/sweep.h) into jobs, one per (scenario, variant, delay, seed); skips jobs whose
// result file exists (resume) and runs this rank's share of the others (all of them without
// mpirun; the unfinished r, r + K, ... as rank r of K), each exactly as `codiff run` would;
// then rank 0 pools every
// (scenario, variant, delay) over its seeds into DIR/sweep.json, sweep.csv and sweep.md. A failed
// job is recorded with its error, the others finish, and the exit code is 1.
// A sweep file whose top level is `drive` holds closed-loop jobs instead
// (pipeline/drive/drive_sweep.h): one per scene x attack x delay x noise x source over the seeds,
// each as `codiff drive` would run that cell, merged into the same three files, a row per cell.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>

#include "pipeline/drive/drive_sweep.h"
#include "pipeline/run/run_episodes.h"
#include "pipeline/run/sweep.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/progress.h"
#include "sim/base/stopwatch.h"
#include "tools/commands.h"
#include "tools/sweep_jobs.h"

namespace codiff::tools {

namespace fs = std::filesystem;

namespace {

struct SweepFlags {
  std::string file;
  std::string out;
  bool merge_only = false;
};

// A job runs as codiff run would; its errors name the job and the variant's fields.
pipeline::RunOptions JobOptions(const pipeline::SweepJob& job) {
  pipeline::RunOptions options;
  options.find_shipped = ShippedWeightsForRun;
  options.where = pipeline::SpecSource::Yaml(
      "job " + job.name, job.variant >= 0 ? "variants[" + std::to_string(job.variant) + "]" : "");
  return options;
}

// Runs one job into its result file, or its error file (and a line on stderr): false then.
bool RunJob(const pipeline::SweepConfig& sweep, const pipeline::SweepJob& job,
            const std::string& out_dir) {
  try {
    const Stopwatch watch;
    const pipeline::RunOutcome outcome =
        pipeline::RunEpisodes(pipeline::JobSpec(sweep, job), JobOptions(job));
    pipeline::JobResult result;
    result.tally = outcome.tally;
    result.range = *outcome.options.range;
    result.description = outcome.description;
    result.settings = outcome.settings;
    result.seconds = watch.Milliseconds() / 1000.0;
    result.inputs = outcome.files;
    pipeline::WriteJobResult(out_dir, sweep, job, result);
    return true;
  } catch (const std::exception& e) {
    pipeline::WriteJobError(out_dir, sweep, job, e.what());
    std::fprintf(stderr, "codiff: job %s failed: %s\n", job.name.c_str(), e.what());
    return false;
  }
}

// The merge's three files, each written whole or not at all.
void WriteMerged(const std::string& out_dir, const std::string& json, const std::string& csv,
                 const std::string& markdown) {
  fs::create_directories(out_dir);
  WriteFileAtomically(out_dir + "/sweep.json", json);
  WriteFileAtomically(out_dir + "/sweep.csv", csv);
  WriteFileAtomically(out_dir + "/sweep.md", markdown);
}

// This rank's share of `count` jobs (named by `name`): the unfinished ones dealt round-robin
// over the ranks, so that a resumed sweep shares out what is left, not what there was; each run
// (`run`: false when one failed) under one progress bar named `label`.
void RunJobsOfRank(std::size_t count, const MpiSession& mpi, const std::string& label,
                   const std::function<std::string(std::size_t)>& name,
                   const std::function<bool(std::size_t)>& finished,
                   const std::function<bool(std::size_t)>& run) {
  // Every finished job checked before any runs, on every rank: a job file of another sweep, or
  // of a scenario or weights file changed since, stops the sweep before it adds results to the
  // folder. No rank writes a job file before every rank has looked.
  std::vector<std::size_t> pending;
  for (std::size_t i = 0; i < count; ++i) {
    if (!finished(i)) pending.push_back(i);
  }
  mpi.Barrier();
  const std::size_t resumed = count - pending.size();
  std::vector<std::size_t> mine;
  for (const std::size_t k : pipeline::IndicesOfRank(pending.size(), mpi.rank(), mpi.ranks())) {
    mine.push_back(pending[k]);
  }
  const std::string bar = mpi.ranks() > 1 ? label + " rank " + std::to_string(mpi.rank()) + "/" +
                                                std::to_string(mpi.ranks())
                                          : label;
  int failed = 0;
  std::string note = resumed ? std::to_string(resumed) + " resumed" : "";
  ProgressBar progress(bar, static_cast<std::int64_t>(mine.size()));
  for (std::size_t k = 0; k < mine.size(); ++k) {
    failed += run(mine[k]) ? 0 : 1;
    note = name(mine[k]) + (resumed ? ", " + std::to_string(resumed) + " resumed" : "") +
           (failed ? ", " + std::to_string(failed) + " failed" : "");
    progress.Update(static_cast<std::int64_t>(k + 1), note);
  }
  progress.Finish(note);
}

}  // namespace

pipeline::SweepResult RunSweepJobs(const pipeline::SweepConfig& sweep, const std::string& out_dir,
                                   const MpiSession& mpi, const std::string& name,
                                   bool merge_only) {
  const std::vector<pipeline::SweepJob> jobs = pipeline::ExpandJobs(sweep);
  CheckWritable(out_dir + "/sweep.json");  // before the jobs, not after them
  if (!merge_only) {
    RunJobsOfRank(
        jobs.size(), mpi, name, [&](std::size_t i) { return jobs[i].name; },
        [&](std::size_t i) { return pipeline::JobFinished(out_dir, sweep, jobs[i]); },
        [&](std::size_t i) { return RunJob(sweep, jobs[i], out_dir); });
  }
  mpi.Barrier();  // every rank's job files are in place before rank 0 reads them
  if (mpi.rank() != 0) return {};
  pipeline::SweepResult result = pipeline::MergeSweep(sweep, jobs, out_dir);
  WriteMerged(out_dir, result.Json(sweep), result.Csv(), result.Markdown());
  return result;
}

namespace {

// A drive job runs as `codiff drive --sources SOURCE` would; its errors name the sweep file's
// fields.
bool RunDriveJob(const pipeline::drive::DriveSweepConfig& sweep,
                 const pipeline::drive::DriveJob& job, const std::string& file,
                 const std::string& out_dir) {
  try {
    const Stopwatch watch;
    pipeline::RunOptions options;
    options.find_shipped = ShippedWeightsForRun;
    options.where = pipeline::drive::DriveJobWhere(file + " (job " + job.name + ")", job);
    const pipeline::drive::DriveReport report =
        pipeline::drive::RunDriveStudy(pipeline::drive::DriveJobSpec(sweep, job), options);
    pipeline::drive::WriteDriveJobResult(out_dir, sweep, job, report,
                                         watch.Milliseconds() / 1000.0);
    return true;
  } catch (const std::exception& e) {
    pipeline::drive::WriteDriveJobError(out_dir, sweep, job, e.what());
    std::fprintf(stderr, "codiff: job %s failed: %s\n", job.name.c_str(), e.what());
    return false;
  }
}

// The drive sweep's jobs, as RunSweepJobs runs a sweep's; rank 0 returns the merge.
pipeline::drive::DriveSweepResult RunDriveSweepJobs(const pipeline::drive::DriveSweepConfig& sweep,
                                                    const SweepFlags& flags,
                                                    const MpiSession& mpi) {
  const std::vector<pipeline::drive::DriveJob> jobs = pipeline::drive::ExpandDriveJobs(sweep);
  CheckWritable(flags.out + "/sweep.json");
  if (!flags.merge_only) {
    RunJobsOfRank(
        jobs.size(), mpi, "drive sweep", [&](std::size_t i) { return jobs[i].name; },
        [&](std::size_t i) { return pipeline::drive::DriveJobFinished(flags.out, sweep, jobs[i]); },
        [&](std::size_t i) { return RunDriveJob(sweep, jobs[i], flags.file, flags.out); });
  }
  mpi.Barrier();
  if (mpi.rank() != 0) return {};
  pipeline::drive::DriveSweepResult result =
      pipeline::drive::MergeDriveSweep(sweep, jobs, flags.out);
  WriteMerged(flags.out, result.Json(sweep), result.Csv(), result.Markdown());
  return result;
}

// Rank 0's summary and exit: a sweep with jobs that have no result fails once the others finish.
void Finish(const MpiSession& mpi, const SweepFlags& flags, const std::string& markdown,
            const std::string& counts, std::size_t jobs, std::size_t incomplete_jobs) {
  int incomplete = 0;
  if (mpi.rank() == 0) {
    std::printf("%s", markdown.c_str());
    std::printf("%s; wrote %s/sweep.json, sweep.csv, sweep.md\n", counts.c_str(),
                flags.out.c_str());
    incomplete = static_cast<int>(incomplete_jobs);
  }
  incomplete = mpi.Broadcast(incomplete);
  if (incomplete > 0 && mpi.rank() == 0) {
    throw MakeError("sweep: ", incomplete, " of ", jobs, " jobs have no result (listed in ",
                    flags.out, "/sweep.md); run the sweep again to retry them");
  }
  if (incomplete > 0) std::exit(1);  // the other ranks: rank 0 has said why
}

void RunDriveSweep(const std::string& text, const SweepFlags& flags) {
  const pipeline::drive::DriveSweepConfig sweep = pipeline::drive::ReadDriveSweep(text, flags.file);
  const MpiSession mpi;
  const pipeline::drive::DriveSweepResult result = RunDriveSweepJobs(sweep, flags, mpi);
  const std::size_t jobs = pipeline::drive::ExpandDriveJobs(sweep).size();
  char counts[128];
  std::snprintf(counts, sizeof(counts), "%zu drive jobs, %.0f s of job time", jobs,
                result.job_seconds);
  Finish(mpi, flags, result.Markdown(), counts, jobs, result.failed.size() + result.missing.size());
}

void RunSweep(const SweepFlags& flags) {
  const std::string text = ReadFileOrThrow(flags.file);
  if (pipeline::drive::IsDriveSweep(text, flags.file)) {
    RunDriveSweep(text, flags);
    return;
  }
  const pipeline::SweepConfig sweep = pipeline::ReadSweepConfig(text, flags.file);
  const MpiSession mpi;
  const pipeline::SweepResult result =
      RunSweepJobs(sweep, flags.out, mpi, "sweep", flags.merge_only);
  const std::size_t jobs = pipeline::ExpandJobs(sweep).size();
  char counts[128];
  std::snprintf(counts, sizeof(counts), "%zu jobs (%zu groups), %.0f s of job time", jobs,
                result.groups.size(), result.job_seconds);
  Finish(mpi, flags, result.Markdown(), counts, jobs, result.failed.size() + result.missing.size());
}

}  // namespace

void AddSweepCommand(CLI::App* app) {
  auto flags = std::make_shared<SweepFlags>();
  CLI::App* cmd = app->add_subcommand(
      "sweep",
      "Scenarios x seeds x noise x delays x methods as jobs, serially or under mpirun, resumable");
  cmd->add_option("sweep", flags->file,
                  "sweep YAML: scenarios, seeds, noise, delays_ms, methods, aligners, frames, "
                  "scan_every, threads, weights, fusion_weights, defence and any setting of a run "
                  "spec; variants (pipeline/run/sweep.h); or, under a top-level 'drive', a "
                  "closed-loop sweep: scenes, seeds, sources, noise, delays_ms, attacks "
                  "(pipeline/drive/drive_sweep.h)")
      ->required();
  cmd->add_option("--out", flags->out, "folder for jobs/*.json and the merged sweep.*")->required();
  cmd->add_flag("--merge-only", flags->merge_only,
                "run no job: merge the job files already in --out");
  cmd->callback([flags] { RunSweep(*flags); });
}

}  // namespace codiff::tools
