// Drive sweeps (pipeline/drive/drive_sweep.h): the file is read strictly and every axis checked
// before a job runs, with the file and the field in each error; cells expand in a fixed order
// under names that say them; the merge reads a job file's episodes back as they were written and
// pairs each cell by seed against its channel's `none` cell, and no other.
#include "pipeline/drive/drive_sweep.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "sim/base/files.h"
#include "tests/error_text.h"

namespace codiff::pipeline::drive {
namespace {

namespace fs = std::filesystem;

const std::string kScenarios = std::string(CODIFF_SOURCE_DIR) + "/scenarios/";
const std::string kCrossing = kScenarios + "drive/crossing.yaml";

// A sweep of the crossing, seeds 11 and 12, with `extra` lines under `drive`.
std::string Sweep(const std::string& extra = "", const std::string& scenes = kCrossing) {
  return "drive:\n  scenes: [" + scenes + "]\n  seeds: [11, 12]\n  frames: 20\n" + extra;
}

std::string ErrorOf(const std::string& text) {
  return ErrorText([&] { ReadDriveSweep(text, "s.yaml"); }, "accepted");
}

TEST(DriveSweep, ExpandsSceneMajorThenAttackDelayNoiseSource) {
  const DriveSweepConfig sweep = ReadDriveSweep(
      Sweep("  sources: [truth-all, none, late/pcm]\n  noise: [0, 0.2]\n  delays_ms: [0, 100]\n"
            "  attacks: [{name: honest}, {name: ghost, attackers: [{fraction: 1, kind: ghost}]}]\n",
            kCrossing + ", " + kScenarios + "drive/stopped_lead.yaml"),
      "s.yaml");
  const std::vector<DriveJob> jobs = ExpandDriveJobs(sweep);
  ASSERT_EQ(jobs.size(), 2u * 2u * 2u * 2u * 3u);
  EXPECT_EQ(jobs[0].name, "crossing_honest_d0_n0_truth-all");
  EXPECT_EQ(jobs[2].name, "crossing_honest_d0_n0_late+pcm");
  EXPECT_EQ(jobs[2].source, "late/pcm");
  EXPECT_EQ(jobs[3].name, "crossing_honest_d0_n0.2_truth-all");
  EXPECT_EQ(jobs[6].name, "crossing_honest_d100_n0_truth-all");
  EXPECT_EQ(jobs[12].name, "crossing_ghost_d0_n0_truth-all");
  EXPECT_EQ(jobs[47].name, "stopped_lead_ghost_d100_n0.2_late+pcm");
  // The job's study: its one source, every seed, its channel.
  const DriveStudySpec spec = DriveJobSpec(sweep, jobs[47]);
  EXPECT_EQ(spec.sources, std::vector<std::string>{"late/pcm"});
  EXPECT_EQ(spec.seeds, (std::vector<std::int64_t>{11, 12}));
  EXPECT_EQ(spec.frames, 20);
  EXPECT_EQ(spec.run.delay_ms, 100.0);
  EXPECT_EQ(spec.run.cooperative.noise_levels, std::vector<double>{0.2});
  ASSERT_EQ(spec.run.attackers.size(), 1u);
  EXPECT_EQ(spec.run.threads, 1);
  // Without delays and attacks a cell's name has neither, and its delay is the scene's.
  const std::vector<DriveJob> plain = ExpandDriveJobs(ReadDriveSweep(Sweep(), "s.yaml"));
  ASSERT_EQ(plain.size(), 4u);  // codiff drive's default sources
  EXPECT_EQ(plain[3].name, "crossing_n0_late+none");
  EXPECT_FALSE(DriveJobSpec(ReadDriveSweep(Sweep(), "s.yaml"), plain[3]).run.delay_ms);
}

TEST(DriveSweep, ASceneWithoutATypologyIsOneLineNamingTheFileAndField) {
  const std::string error = ErrorOf(Sweep("", kScenarios + "intersection.yaml"));
  EXPECT_EQ(error, "s.yaml: field 'drive.scenes': " + kScenarios +
                       "intersection.yaml has no 'drive.typology' (a drive job runs a closed-loop "
                       "scene, e.g. scenarios/drive/crossing.yaml)");
  EXPECT_EQ(error.find('\n'), std::string::npos);
}

TEST(DriveSweep, RefusesABadFileBeforeAnyJob) {
  const auto has = [](const std::string& error, const std::string& part) {
    EXPECT_NE(error.find(part), std::string::npos) << error;
  };
  has(ErrorOf(Sweep("  colour: red\n")), "s.yaml:5: unknown key 'drive.colour'");
  has(ErrorOf("scenarios: [" + kCrossing + "]\n" + Sweep()), "s.yaml:1: unknown key 'scenarios'");
  has(ErrorOf("drive:\n  scenes: [" + kCrossing + "]\n  seeds: []\n"),
      "s.yaml: field 'drive.seeds': expected a non-empty list");
  has(ErrorOf(Sweep("", kCrossing + ", " + kCrossing)), "'drive.scenes': " + kCrossing + " is");
  has(ErrorOf(Sweep("", kScenarios + "nope.yaml")), "s.yaml: field 'drive.scenes': ");
  has(ErrorOf(Sweep("  sources: [none, magic]\n")),
      "s.yaml: field 'drive.sources': 'magic': no method 'magic'");
  has(ErrorOf(Sweep("  sources: [late, late/none]\n")),
      "s.yaml: field 'drive.sources': 'late/none' is late/none, listed twice");
  has(ErrorOf(Sweep("  noise: [-1]\n")), "s.yaml: field 'drive.noise': expected levels >= 0");
  has(ErrorOf(Sweep("  delays_ms: [2000]\n")),
      "s.yaml: field 'drive.delays_ms': expected less than the run's 20 frames");
  has(ErrorOf(Sweep("  attacks: [{name: a/b}]\n")), "'drive.attacks[0].name': expected 1-64");
  has(ErrorOf(Sweep("  attacks: [{name: a}, {name: a}]\n")),
      "'drive.attacks[1].name': 'a' is listed twice");
  has(ErrorOf(Sweep("  attacks: [{name: a, attackers: [{agents: [7], kind: ghost}]}]\n")),
      "s.yaml: field 'drive.attacks[0].attackers' on scenario crossing: ");
  has(ErrorOf(Sweep("  attacks: [{name: a, attackers: [{agents: [0], kind: ghost}]}]\n")),
      "s.yaml: field 'drive.attacks[0].attackers': agent 0 is the ego");
  has(ErrorOf(Sweep("  weights: nope.pt\n")), "s.yaml: field 'drive.weights': no file 'nope.pt'");
  has(ErrorOf(Sweep("  threads: 0\n")), "s.yaml: field 'drive.threads': expected 1..64");
  EXPECT_TRUE(IsDriveSweep(Sweep(), "s.yaml"));
  EXPECT_FALSE(IsDriveSweep("scenarios: [a.yaml]\n", "s.yaml"));
}

EpisodeResult Ran(const std::string& source, std::int64_t seed, bool collided, double ttc) {
  EpisodeResult r;
  r.source = source, r.seed = seed, r.collided = collided;
  r.end = collided ? "collision" : "completed";
  r.collided_with = collided ? "foe" : "";
  r.min_ttc = ttc, r.min_distance = collided ? 0.0 : 3.25;
  r.first_tracked_time = collided ? INFINITY : 1.5;  // one that crashed was never warned
  r.first_tracked_distance = collided ? INFINITY : 40.0;
  r.hard_brakes = collided ? 0 : 1, r.route_completion = collided ? 0.5 : 1.0;
  r.drawn = {{"ego_speed", 12.5}};
  r.score = DrivingScore(r), r.wall_seconds = 1.0;
  return r;
}

// Writes job `job`'s file as a run of `episodes` would have.
void WriteJob(const std::string& out, const DriveSweepConfig& sweep, const DriveJob& job,
              std::vector<EpisodeResult> episodes) {
  DriveReport report = MakeDriveReport(std::move(episodes), {}, "test", {});
  report.files = {kCrossing};
  WriteDriveJobResult(out, sweep, job, report, 2.0);
}

TEST(DriveSweep, MergePairsEachCellBySeedWithItsChannelsNone) {
  const DriveSweepConfig sweep =
      ReadDriveSweep(Sweep("  sources: [truth-all, none]\n  noise: [0, 0.2]\n"), "s.yaml");
  const std::vector<DriveJob> jobs = ExpandDriveJobs(sweep);  // truth-all, none at 0 and 0.2
  const std::string out = ::testing::TempDir() + "/codiff_drive_sweep_test";
  fs::remove_all(out);
  // At σ 0 none crashes on seed 11 and truth-all on 12; at σ 0.2 only none's job has run.
  WriteJob(out, sweep, jobs[0], {Ran("truth-all", 11, false, 2.5), Ran("truth-all", 12, true, 0)});
  WriteJob(out, sweep, jobs[1], {Ran("none", 11, true, 0.0), Ran("none", 12, false, INFINITY)});
  WriteJob(out, sweep, jobs[3], {Ran("none", 11, false, 1.0), Ran("none", 12, false, 1.0)});
  WriteDriveJobError(out, sweep, jobs[2], "it broke");
  EXPECT_TRUE(DriveJobFinished(out, sweep, jobs[0]));
  EXPECT_FALSE(DriveJobFinished(out, sweep, jobs[2]));
  const DriveSweepResult merged = MergeDriveSweep(sweep, jobs, out);
  ASSERT_EQ(merged.cells.size(), 3u);
  const DriveRow& oracle = merged.cells[0].row;
  EXPECT_EQ(oracle.collisions.k, 1);
  EXPECT_EQ(oracle.worse_than_none, 1);   // seed 12
  EXPECT_EQ(oracle.better_than_none, 1);  // seed 11
  EXPECT_EQ(oracle.median_min_ttc, 1.25);
  EXPECT_EQ(oracle.median_first_tracked, 40.0);        // seed 11's, written and read back
  EXPECT_EQ(oracle.never_tracked, 1);                  // seed 12's null
  EXPECT_EQ(merged.cells[1].row.worse_than_none, -1);  // none itself
  EXPECT_EQ(merged.cells[2].row.collisions.k, 0);
  // The episodes as written, inf and all.
  EXPECT_EQ(merged.cells[1].episodes[1].min_ttc, INFINITY);
  EXPECT_EQ(merged.cells[1].episodes[0].score, Ran("none", 11, true, 0.0).score);
  ASSERT_EQ(merged.failed.size(), 1u);
  EXPECT_EQ(merged.failed[0].second, "it broke");
  EXPECT_EQ(merged.job_seconds, 6.0);
  EXPECT_NE(merged.Markdown().find("| truth-all | 2 | 1/2 0.50 [0.09, 0.91] |"), std::string::npos)
      << merged.Markdown();
  EXPECT_NE(merged.Csv().find("crossing,,,0,truth-all,2,1,0.500000,"), std::string::npos)
      << merged.Csv();
  // The warning: seed 11's 40 m, seed 12 never warned.
  EXPECT_NE(merged.Markdown().find("| 40.0 (1-) |"), std::string::npos) << merged.Markdown();
  EXPECT_NE(merged.Csv().find(",40.000000,1,"), std::string::npos) << merged.Csv();
  // A job file of another sweep is refused, not merged.
  DriveSweepConfig other = sweep;
  other.frames = 30;
  EXPECT_NE(
      ErrorText([&] { DriveJobFinished(out, other, jobs[0]); }).find("a job of another sweep"),
      std::string::npos);
}

}  // namespace
}  // namespace codiff::pipeline::drive
