// `codiff sweep` on a drive sweep file as a user meets it: each cell's job gives, episode by
// episode, the numbers `codiff drive` gives for that cell, and the merge pairs it against none
// as `codiff drive` does; a second run resumes every job; a scene without drive.typology fails
// before any job, in one line naming the file and the field.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"

namespace codiff {
namespace {

namespace fs = std::filesystem;

const std::string kCodiff = testing_cli::Codiff();  // $CODIFF_CLI: another build

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = testing_cli::TempIn("codiff_drive_sweep_cli_test", name);
  WriteFileAtomically(path, text);
  return path;
}

// `codiff drive ARGS --out PREFIX`'s report (null, the test failed, when the run fails).
nlohmann::json DriveReport(std::vector<std::string> args, const std::string& prefix) {
  args.insert(args.begin(), {kCodiff, "drive"});
  args.insert(args.end(), {"--out", prefix});
  const ProcessResult drive = RunProcess(args);
  EXPECT_EQ(drive.exit_code, 0) << drive.output;
  if (drive.exit_code != 0) return nullptr;
  return nlohmann::json::parse(ReadFileOrThrow(prefix + ".json"));
}

// An episode without its wall time (the machine's, not the episode's).
nlohmann::json Numbers(nlohmann::json episode) {
  episode.erase("wall_s");
  return episode;
}

TEST(CodiffDriveSweep, EachCellsEpisodesAreCodiffDrivesAndResume) {
  const std::string crossing = testing_cli::kScenarios + "/drive/crossing.yaml";
  const std::string file =
      Write("crossing.yaml", "drive:\n  scenes: [" + crossing +
                                 "]\n  seeds: [11, 12]\n  sources: [truth-all, none]\n"
                                 "  frames: 20\n");
  const std::string out = testing_cli::TempIn("codiff_drive_sweep_cli_test", "out");
  fs::remove_all(out);
  const ProcessResult sweep = RunProcess({kCodiff, "sweep", file, "--out", out});
  ASSERT_EQ(sweep.exit_code, 0) << sweep.output;
  // The same cells as one study: the sweep's one libtorch thread per job.
  const nlohmann::json study =
      DriveReport({crossing, "--seeds", "11,12", "--sources", "truth-all,none", "--frames", "20",
                   "--threads", "1"},
                  testing_cli::TempIn("codiff_drive_sweep_cli_test", "drive"));
  ASSERT_FALSE(study.is_null());
  const nlohmann::json merged = nlohmann::json::parse(ReadFileOrThrow(out + "/sweep.json"));
  ASSERT_EQ(merged["cells"].size(), 2u);
  for (const std::string source : {"truth-all", "none"}) {
    const nlohmann::json job =
        nlohmann::json::parse(ReadFileOrThrow(out + "/jobs/crossing_n0_" + source + ".json"));
    std::vector<nlohmann::json> mine, theirs;
    for (const nlohmann::json& e : job["episodes"]) mine.push_back(Numbers(e));
    for (const nlohmann::json& e : study["episodes"]) {
      if (e["source"] == source) theirs.push_back(Numbers(e));
    }
    ASSERT_EQ(mine.size(), 2u) << source;
    EXPECT_EQ(mine, theirs) << source;
    // A method cell's channel and weights are the study's (an oracle cell loads none).
    if (source == "none") {
      EXPECT_EQ(job["source"], study["source"]);
    }
  }
  // The merge's pairing against none is the study's.
  const nlohmann::json &row = merged["cells"][0]["row"], &theirs = study["rows"][0];
  EXPECT_EQ(row["source"], "truth-all");
  for (const char* key : {"collisions", "mean_score", "median_min_ttc_s", "hard_brakes_per_episode",
                          "collided_where_none_did_not", "safe_where_none_collided",
                          "median_first_tracked_distance_m", "never_tracked"}) {
    EXPECT_EQ(row[key], theirs[key]) << key;
  }
  const std::string csv = ReadFileOrThrow(out + "/sweep.csv");
  const ProcessResult again = RunProcess({kCodiff, "sweep", file, "--out", out});
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("2 resumed"), std::string::npos) << again.output;
  EXPECT_EQ(ReadFileOrThrow(out + "/sweep.csv"), csv);
}

TEST(CodiffDriveSweep, ASceneWithoutATypologyFailsBeforeAnyJob) {
  const std::string intersection = testing_cli::kScenarios + "/intersection.yaml";
  const std::string file =
      Write("no_typology.yaml", "drive:\n  scenes: [" + intersection + "]\n  seeds: [1]\n");
  const std::string out = testing_cli::TempIn("codiff_drive_sweep_cli_test", "bad");
  fs::remove_all(out);
  const ProcessResult r = RunProcess({kCodiff, "sweep", file, "--out", out});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: " + file + ": field 'drive.scenes': " + intersection +
                          " has no 'drive.typology' (a drive job runs a closed-loop scene, e.g. "
                          "scenarios/drive/crossing.yaml)\n");
  EXPECT_FALSE(fs::exists(out));  // nothing written
}

// --open-loop: each method source also watches each seed with the ego SUMO-driven. Its row
// gains the open-loop AP; its driving numbers stay the closed-loop episodes' own.
TEST(CodiffDriveSweep, OpenLoopEpisodesGiveTheRowItsOpenLoopApOnly) {
  // The truck ahead is in view from the first tick: both APs have a truth to score.
  const std::string scene = testing_cli::kScenarios + "/drive/stopped_lead.yaml";
  const std::string prefix = testing_cli::TempIn("codiff_drive_sweep_cli_test", "open");
  const auto run = [&](bool open_loop) {
    std::vector<std::string> args{kCodiff, "drive",    scene, "--seeds", "11",  "--sources",
                                  "none",  "--frames", "20",  "--out",   prefix};
    if (open_loop) args.push_back("--open-loop");
    const ProcessResult drive = RunProcess(args);
    EXPECT_EQ(drive.exit_code, 0) << drive.output;
    return nlohmann::json::parse(ReadFileOrThrow(prefix + ".json"));
  };
  const nlohmann::json closed = run(false), open = run(true);
  ASSERT_EQ(open["episodes"].size(), 2u);
  EXPECT_EQ(open["episodes"][0]["open_loop"], false);
  EXPECT_EQ(open["episodes"][1]["open_loop"], true);
  ASSERT_EQ(open["rows"].size(), 1u);
  const nlohmann::json& row = open["rows"][0];
  EXPECT_EQ(row["episodes"], 1);
  EXPECT_TRUE(row["open_loop_ap50"].is_number()) << row.dump();
  EXPECT_TRUE(closed["rows"][0]["open_loop_ap50"].is_null());
  // The closed-loop episode and row are those of a run without --open-loop.
  EXPECT_EQ(Numbers(open["episodes"][0]), Numbers(closed["episodes"][0]));
  for (const std::string key : {"collisions", "mean_score", "closed_loop_ap50"}) {
    EXPECT_EQ(row[key], closed["rows"][0][key]) << key;
  }
}

// The stopped lead as F-Cooper sees it, alone and with late fusion's boxes beyond its grid: its
// fused map is the ego's ±48 m grid, so its first warning of the stopped car comes from inside
// 48 m; with +late the partners' own boxes of it reach the tracker from farther out, so the
// warning comes from beyond the grid (extended: two method episodes of up to 8 s).
TEST(CodiffDriveReach, LateBeyondTheGridWarnsFromBeyondTheFeatureMap) {
  const std::string scene = testing_cli::kScenarios + "/drive/stopped_lead.yaml";
  const nlohmann::json report =
      DriveReport({scene, "--seeds", "11", "--sources", "fcooper,fcooper+late", "--frames", "80",
                   "--threads", "2"},
                  testing_cli::TempIn("codiff_drive_sweep_cli_test", "reach"));
  ASSERT_FALSE(report.is_null());
  ASSERT_EQ(report["episodes"].size(), 2u);
  EXPECT_EQ(report["episodes"][1]["source"], "fcooper+late/none");
  const nlohmann::json& map = report["episodes"][0]["first_tracked_distance_m"];
  const nlohmann::json& reach = report["episodes"][1]["first_tracked_distance_m"];
  ASSERT_FALSE(reach.is_null()) << report["episodes"][1].dump();
  EXPECT_GT(reach.get<double>(), 48.0);
  if (!map.is_null()) {
    EXPECT_LT(map.get<double>(), 48.0);
  }
}

}  // namespace
}  // namespace codiff
