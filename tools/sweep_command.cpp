// codiff sweep SWEEP.yaml --out DIR [--merge-only]
//   mpirun -n K codiff sweep SWEEP.yaml --out DIR
// Expands scenarios x variants x seeds x noise x delays x methods x aligners
// (pipeline/run/sweep.h) into jobs, one per (scenario, variant, delay, seed); runs this
// rank's jobs (all of them without mpirun; jobs r, r + K, ... as rank r of K), each exactly as
// `codiff run` would, skipping jobs whose result file exists (resume); then rank 0 pools every
// (scenario, variant, delay) over its seeds into DIR/sweep.json, sweep.csv and sweep.md. A failed
// job is recorded with its error, the others finish, and the exit code is 1.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <string>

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

}  // namespace

pipeline::SweepResult RunSweepJobs(const pipeline::SweepConfig& sweep, const std::string& out_dir,
                                   const MpiSession& mpi, const std::string& name,
                                   bool merge_only) {
  const std::vector<pipeline::SweepJob> jobs = pipeline::ExpandJobs(sweep);
  CheckWritable(out_dir + "/sweep.json");  // before the jobs, not after them
  const std::vector<pipeline::SweepJob> mine = pipeline::JobsOfRank(jobs, mpi.rank(), mpi.ranks());
  if (!merge_only) {
    int skipped = 0, failed = 0;
    std::string note;
    const std::string label = mpi.ranks() > 1 ? name + " rank " + std::to_string(mpi.rank()) + "/" +
                                                    std::to_string(mpi.ranks())
                                              : name;
    // Every finished job checked before any runs: a job file of another sweep, or of a scenario
    // or weights file changed since, stops the sweep before it adds results to the folder.
    std::vector<bool> finished;
    for (const pipeline::SweepJob& job : mine) {
      finished.push_back(pipeline::JobFinished(out_dir, sweep, job));
    }
    ProgressBar progress(label, static_cast<std::int64_t>(mine.size()));
    for (std::size_t i = 0; i < mine.size(); ++i) {
      const pipeline::SweepJob& job = mine[i];
      if (finished[i]) {
        ++skipped;
      } else {
        failed += RunJob(sweep, job, out_dir) ? 0 : 1;
      }
      note = job.name + (skipped ? ", " + std::to_string(skipped) + " resumed" : "") +
             (failed ? ", " + std::to_string(failed) + " failed" : "");
      progress.Update(static_cast<std::int64_t>(i + 1), note);
    }
    progress.Finish(note);
  }
  mpi.Barrier();  // every rank's job files are in place before rank 0 reads them
  if (mpi.rank() != 0) return {};
  pipeline::SweepResult result = pipeline::MergeSweep(sweep, jobs, out_dir);
  const std::string out = out_dir + "/";
  fs::create_directories(out_dir);
  WriteFileAtomically(out + "sweep.json", result.Json(sweep));
  WriteFileAtomically(out + "sweep.csv", result.Csv());
  WriteFileAtomically(out + "sweep.md", result.Markdown());
  return result;
}

namespace {

void RunSweep(const SweepFlags& flags) {
  const pipeline::SweepConfig sweep =
      pipeline::ReadSweepConfig(ReadFileOrThrow(flags.file), flags.file);
  const MpiSession mpi;
  const pipeline::SweepResult result =
      RunSweepJobs(sweep, flags.out, mpi, "sweep", flags.merge_only);
  int incomplete = 0;
  if (mpi.rank() == 0) {
    std::printf("%s", result.Markdown().c_str());
    std::printf(
        "%zu jobs (%zu groups), %.0f s of job time; wrote %s/sweep.json, sweep.csv, "
        "sweep.md\n",
        pipeline::ExpandJobs(sweep).size(), result.groups.size(), result.job_seconds,
        flags.out.c_str());
    incomplete = static_cast<int>(result.failed.size() + result.missing.size());
  }
  incomplete = mpi.Broadcast(incomplete);
  if (incomplete > 0 && mpi.rank() == 0) {
    throw MakeError("sweep: ", incomplete, " of ", pipeline::ExpandJobs(sweep).size(),
                    " jobs have no result (listed in ", flags.out,
                    "/sweep.md); run the sweep again to retry them");
  }
  if (incomplete > 0) std::exit(1);  // the other ranks: rank 0 has said why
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
                  "spec; variants (pipeline/run/sweep.h)")
      ->required();
  cmd->add_option("--out", flags->out, "folder for jobs/*.json and the merged sweep.*")->required();
  cmd->add_flag("--merge-only", flags->merge_only,
                "run no job: merge the job files already in --out");
  cmd->callback([flags] { RunSweep(*flags); });
}

}  // namespace codiff::tools
