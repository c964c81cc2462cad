// The detector and cooperative commands as a user meets them, on the shipped weights: a short
// online run prints its AP table, bad weights and bad flags fail with one line.
#include <gtest/gtest.h>

#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "cli_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"
#include "tests/detector/damaged_weights.h"

namespace codiff {
namespace {
namespace fs = std::filesystem;

const std::string kCodiff = testing_cli::Codiff();  // $CODIFF_CLI: another build
const std::string kScenarios = testing_cli::kScenarios;
const std::string kWeights = std::string(CODIFF_SOURCE_DIR) + "/models/pointpillars_cpu.pt";

std::string Temp(const std::string& name) {
  return testing_cli::TempIn("codiff_detector_cli_test", name);
}

TEST(CodiffDetect, ShippedWeightsFindVehiclesAndWriteEvalFiles) {
  const std::string out = Temp("detect");
  const ProcessResult r =
      RunProcess({kCodiff, "detect", kScenarios + "/intersection.yaml", "--weights", kWeights,
                  "--frames", "3", "--threads", "1", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("invisible GT ignored"), std::string::npos) << r.output;
  // The saved detections score the same through `codiff eval` (same protocol, same numbers).
  const ProcessResult e = RunProcess({kCodiff, "eval", "--detections", out + "_detections.json",
                                      "--gt", out + "_gt.json", "--invisible", "ignore", "--range",
                                      "-48", "-48", "48", "48", "--out", out + "_rescored"});
  ASSERT_EQ(e.exit_code, 0) << e.output;
  EXPECT_EQ(ReadFileOrThrow(out + "_rescored.csv"), ReadFileOrThrow(out + ".csv"));
}

// Regression: with no ground truth (here: no vehicle has the 100000 ego points --min-points
// asks for; then a range away from every box) AP printed and was written as 0. The tables say
// "no ground truth", the JSON holds null and the CSV an empty field, in detect's and eval's files.
TEST(CodiffDetect, NoGroundTruthIsNoApInTablesAndFiles) {
  const std::string out = Temp("no_truth");
  const ProcessResult r = RunProcess({kCodiff, "detect", kScenarios + "/intersection.yaml",
                                      "--weights", kWeights, "--frames", "2", "--seeds", "21,22",
                                      "--threads", "1", "--min-points", "100000", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("\nall          0.50 no ground truth        0"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("\nAP@0.5 no ground truth (2 episodes)\n"), std::string::npos)
      << r.output;
  EXPECT_NE(ReadFileOrThrow(out + ".csv").find("\nall,0.5,,0,"), std::string::npos);
  for (const nlohmann::json& row : nlohmann::json::parse(ReadFileOrThrow(out + ".json"))["rows"]) {
    EXPECT_TRUE(row["ap"].is_null()) << row.dump();
  }
  const nlohmann::json quality = nlohmann::json::parse(ReadFileOrThrow(out + "_quality.json"));
  EXPECT_TRUE(quality["ap@0.5"]["ap"].is_null()) << quality.dump();
  // The same files through eval, with boxes and truth but a range that holds none of them.
  const ProcessResult e = RunProcess({kCodiff, "eval", "--detections", out + "_detections.json",
                                      "--gt", out + "_gt.json", "--range", "500", "500", "600",
                                      "600", "--baseline", out + "_detections.json"});
  ASSERT_EQ(e.exit_code, 0) << e.output;
  EXPECT_NE(e.output.find("\nall          0.50 no ground truth        0        0        0\n"),
            std::string::npos)
      << e.output;
  EXPECT_NE(e.output.find(": AP@0.5 no ground truth, AP@0.7 no ground truth\n"), std::string::npos)
      << e.output;
  EXPECT_NE(e.output.find("AP@0.5 minus baseline, 95 % interval: no ground truth (2 episodes): "
                          "untested (no ground truth)\n"),
            std::string::npos)
      << e.output;
}

TEST(CodiffDetect, CorruptWeightsFailWithOneLineNamingTheFile) {
  const std::string weights = Temp("corrupt.pt");
  std::ofstream(weights) << "this is not a weights file";
  const ProcessResult r = RunProcess({kCodiff, "detect", kScenarios + "/intersection.yaml",
                                      "--weights", weights, "--frames", "2"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output,
            "codiff: error: " + weights + ": not a readable weights file (corrupt or truncated)\n");
}

// Regression: weights whose TorchScript source is damaged (the zip whole) failed as an internal
// error that named no file, for the detector's weights and a fusion method's alike.
TEST(CodiffDetect, WeightsWithADamagedTorchScriptSourceFailNamingTheFile) {
  const std::string weights = Temp("damaged_source.pt");
  testing_weights::WriteWithDamagedTorchScript(kWeights, weights);
  const std::string expected =
      "codiff: error: " + weights + ": not a readable weights file (corrupt or truncated)\n";
  const ProcessResult detect = RunProcess({kCodiff, "detect", kScenarios + "/intersection.yaml",
                                           "--weights", weights, "--frames", "2"});
  EXPECT_EQ(detect.exit_code, 1);
  EXPECT_EQ(detect.output, expected);
  const ProcessResult run = RunProcess(
      {kCodiff, "run", kScenarios + "/intersection.yaml", "--frames", "10", "--scan-every", "5",
       "--methods", "fcooper", "--aligners", "none", "--fusion-weights", "fcooper=" + weights});
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_EQ(run.output, expected);
}

TEST(CodiffDetect, TheShippedWeightsAreFoundFromAnyWorkingDirectory) {
  const std::string png = Temp("from_elsewhere.png");
  fs::remove(png);
  const ProcessResult r =
      RunProcess({"sh", "-c",
                  "cd / && exec " + kCodiff + " detect " + kScenarios +
                      "/intersection.yaml --frames 1 --threads 1 --png " + png});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("models/pointpillars_cpu.pt"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::is_regular_file(png));
}

TEST(CodiffDetect, APictureOfAFrameThatIsNotEvaluatedIsAnError) {
  const std::string png = Temp("frame99.png");
  const ProcessResult r =
      RunProcess({kCodiff, "detect", kScenarios + "/intersection.yaml", "--weights", kWeights,
                  "--frames", "2", "--png", png, "--png-frame", "99"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: --png-frame: expected an evaluated frame below 2, got 99\n");
  EXPECT_FALSE(fs::exists(png));
}

// The picture is of frame 0, but it is written with the results: interrupted after frame 0, a
// run leaves neither (a picture without its results looks like a finished run).
TEST(CodiffDetect, AnInterruptedRunLeavesNeitherItsPictureNorItsResults) {
  std::signal(SIGINT, SIG_DFL);  // a shell may start us with SIGINT ignored; the child inherits it
  const std::string out = Temp("interrupted"), png = Temp("interrupted.png");
  const std::string log = Temp("interrupted.log");
  for (const std::string& stale : {out + ".json", png, log}) fs::remove(stale);
  // stderr to a file: the progress bar prints a line every 10 % there (frame 2 of 20).
  BackgroundProcess run({"sh", "-c",
                         "exec \"$0\" detect \"$1\" --frames 20 --threads 1 --png \"$2\" "
                         "--out \"$3\" 2> \"$4\"",
                         kCodiff, kScenarios + "/intersection.yaml", png, out, log});
  bool past_frame_zero = false;
  for (int i = 0; i < 1200 && !past_frame_zero; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    past_frame_zero = fs::exists(log) && ReadFileOrThrow(log).find("] 2/20") != std::string::npos;
  }
  ASSERT_TRUE(past_frame_zero) << "the run never reached frame 2";
  kill(run.pid(), SIGINT);
  run.Stop();
  EXPECT_FALSE(fs::exists(png));
  EXPECT_FALSE(fs::exists(out + ".json"));
}

TEST(CodiffDetect, AFolderGivenAsWeightsIsNamedAsSuch) {
  const ProcessResult r =
      RunProcess({kCodiff, "detect", kScenarios + "/intersection.yaml", "--weights", kScenarios});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output,
            "codiff: error: " + kScenarios + ": is a folder, expected a weights file (.pt)\n");
}

TEST(CodiffTrain, ResumeWithoutACheckpointIsAnError) {
  const std::string out = Temp("no_checkpoint");
  fs::remove_all(out);
  const ProcessResult r =
      RunProcess({kCodiff, "train", "detector", "--scenario", kScenarios + "/intersection.yaml",
                  "--out", out, "--steps", "2", "--resume"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: --resume: " + out +
                          "/checkpoint.pt does not exist (drop --resume to start afresh)\n");
  EXPECT_FALSE(fs::exists(out));
}

// A resumed run replays its stream of samples to the checkpoint's step: one on another scenario
// or seed would go on with samples the checkpoint's run never drew, so it is refused, naming both.
TEST(CodiffTrain, ResumeRefusesAnotherStreamThanTheCheckpoints) {
  const std::string out = Temp("resume_stream");
  fs::remove_all(out);
  const auto train = [&out](const std::string& scenario, const std::vector<std::string>& extra) {
    std::vector<std::string> args{kCodiff,  "train",        "detector", "--scenario",
                                  scenario, "--out",        out,        "--episode-frames",
                                  "5",      "--pool",       "1",        "--threads",
                                  "1",      "--scan-every", "5"};
    args.insert(args.end(), extra.begin(), extra.end());
    return RunProcess(args);
  };
  const std::string intersection = kScenarios + "/intersection.yaml";
  const std::string urban = kScenarios + "/urban_grid.yaml";
  ASSERT_EQ(train(intersection, {"--steps", "1"}).exit_code, 0);
  const std::string config = ReadFileOrThrow(out + "/train_config.yaml");
  const std::string digest = "fnv1a64 " + Fnv1aHex(ReadFileOrThrow(intersection));
  ProcessResult r = train(urban, {"--steps", "2", "--resume"});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("codiff: error: " + out +
                          "/checkpoint.pt: trained on another stream "
                          "than this run's (checkpoint --scenario " +
                          intersection + " (" + digest + "), this run --scenario " + urban),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("drop --resume to start afresh"), std::string::npos) << r.output;
  EXPECT_EQ(ReadFileOrThrow(out + "/train_config.yaml"), config);  // refused before writing
  r = train(intersection, {"--steps", "2", "--resume", "--first-seed", "5"});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("checkpoint --first-seed 1000, this run --first-seed 5"),
            std::string::npos)
      << r.output;
  // The checkpoint's own stream resumes, for more steps.
  r = train(intersection, {"--steps", "2", "--resume"});
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("2 steps x batch 2"), std::string::npos) << r.output;
}

TEST(CodiffRun, ADelayLongerThanTheRunIsAnError) {
  const ProcessResult r = RunProcess({kCodiff, "run", kScenarios + "/intersection.yaml",
                                      "--weights", kWeights, "--frames", "20", "--delay", "1e12"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output,
            "codiff: error: --delay: expected less than the run's 20 frames x 100 ms = "
            "2000 ms, got 1e+12 ms\n");
}

// With --scan-every the ticks delayed messages come from are scanned as history: ticks 0, 5
// and 10 are evaluated, and a 200 ms (2-tick) delay delivers both senders' messages at 5 and 10
// (from ticks 3 and 8); at tick 0 there is no data that old yet.
// An --out that cannot be written is refused before the run, saying why, not after it; a
// missing folder is created, as `codiff traffic` does.
TEST(CodiffRun, AnOutThatCannotBeWrittenIsRefusedBeforeTheRun) {
  const std::string file = Temp("out_is_a_file");
  WriteFileAtomically(file, "x");
  const ProcessResult under_file =
      RunProcess({kCodiff, "run", kScenarios + "/intersection.yaml", "--weights", kWeights,
                  "--frames", "3", "--methods", "none", "--out", file + "/run"});
  EXPECT_NE(under_file.exit_code, 0);
  EXPECT_EQ(under_file.output.find("AP@0.5"), std::string::npos) << under_file.output;
  EXPECT_NE(under_file.output.find(file + "/run.json: cannot create its folder " + file + ": "),
            std::string::npos)
      << under_file.output;
  const std::string folder = Temp("out_is_a_folder");
  std::filesystem::create_directories(folder + ".json");
  const ProcessResult on_folder =
      RunProcess({kCodiff, "run", kScenarios + "/intersection.yaml", "--weights", kWeights,
                  "--frames", "3", "--methods", "none", "--out", folder});
  EXPECT_NE(on_folder.exit_code, 0);
  EXPECT_NE(on_folder.output.find(folder + ".json: is a folder, expected a file name"),
            std::string::npos)
      << on_folder.output;
  const std::string nested = Temp("out_missing") + "/a/b/run";
  const ProcessResult created =
      RunProcess({kCodiff, "run", kScenarios + "/intersection.yaml", "--weights", kWeights,
                  "--frames", "1", "--methods", "none", "--out", nested});
  ASSERT_EQ(created.exit_code, 0) << created.output;
  EXPECT_TRUE(std::filesystem::is_regular_file(nested + ".json"));
}

TEST(CodiffRun, DelayedMessagesArriveWhenTicksAreSkipped) {
  const std::string out = Temp("delay");
  const ProcessResult r =
      RunProcess({kCodiff, "run", kScenarios + "/intersection.yaml", "--weights", kWeights,
                  "--seed", "3", "--frames", "15", "--scan-every", "5", "--delay", "200",
                  "--methods", "none,late", "--aligners", "none", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json report = nlohmann::json::parse(ReadFileOrThrow(out + ".json"));
  EXPECT_EQ(report["frames"].get<int>(), 3);
  for (const nlohmann::json& row : report["rows"]) {
    if (row["method"] != "late") continue;
    EXPECT_EQ(row["defence"]["honest_messages"].get<int>(), 4) << row.dump();
  }
}

TEST(CodiffRun, OnlineLateFusionWithPcmPrintsTheTable) {
  const std::string out = Temp("run");
  const ProcessResult r =
      RunProcess({kCodiff, "run", kScenarios + "/intersection.yaml", "--weights", kWeights,
                  "--frames", "3", "--noise", "0,0.4", "--methods", "none,late,fcooper,attfuse",
                  "--aligners", "none,pcm", "--threads", "1", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("late    pcm"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("fcooper pcm"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("attfuse none"), std::string::npos) << r.output;
  const std::string json = ReadFileOrThrow(out + ".json");
  EXPECT_NE(json.find("\"aligner\": \"pcm\""), std::string::npos) << json;
  // A feature message is the shipped detector's map: 192 channels x 120 x 120 cells in float32.
  EXPECT_NE(json.find("\"mbit_per_message\": 88.4736"), std::string::npos) << json;
}

TEST(CodiffRun, SeveralSeedsArePooledWithBootstrapIntervals) {
  const std::string out = Temp("run_seeds");
  const ProcessResult r =
      RunProcess({kCodiff, "run", kScenarios + "/intersection.yaml", "--weights", kWeights,
                  "--frames", "3", "--seeds", "5,6", "--noise", "0,0.4", "--methods", "none,late",
                  "--aligners", "none", "--threads", "1", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("AP over 2 episodes"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("late/none @ 0.4    - late/none @ 0"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("late/none @ 0      - none/- @ 0"), std::string::npos) << r.output;
  const std::string json = ReadFileOrThrow(out + ".json");
  EXPECT_NE(json.find("\"episodes\": 2"), std::string::npos) << json;
  EXPECT_NE(json.find("\"ap50_difference\""), std::string::npos) << json;
}

TEST(CodiffRun, ASeedGivenTwiceIsAnError) {
  // detect too: it ran the episode twice under one name, pooling each frame twice.
  for (const char* command : {"run", "detect"}) {
    const ProcessResult r = RunProcess({kCodiff, command, kScenarios + "/intersection.yaml",
                                        "--weights", kWeights, "--seeds", "5,6,5"});
    EXPECT_EQ(r.exit_code, 1) << command;
    EXPECT_EQ(r.output, "codiff: error: --seeds: seed 5 given twice (one episode per seed)\n")
        << command;
  }
}

// A sampling setting only the weights can refuse (t_start past their schedule) is named as the
// flag that set it, with the weights' file.
TEST(CodiffRun, ATcmStartPastTheWeightsScheduleNamesTheFlag) {
  const ProcessResult r =
      RunProcess({kCodiff, "run", kScenarios + "/intersection.yaml", "--weights", kWeights,
                  "--methods", "codiff", "--tcm-start", "5000", "--frames", "2"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output.rfind("codiff: error: --tcm-start: not for the weights ", 0), 0u) << r.output;
}

TEST(CodiffRun, TcmFlagsNeedATcmMethod) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases{
      {{"--methods", "late", "--tcm-steps", "2"},
       "--tcm-steps: read by codiff and codiff-latent only, and --methods has neither"},
      {{"--methods", "attfuse", "--tcm-base", "all"},
       "--tcm-base: read by codiff, codiff-latent and codiff-base only, and --methods has none "
       "of them"}};
  for (const auto& [flags, expected] : cases) {
    std::vector<std::string> args{kCodiff, "run", kScenarios + "/intersection.yaml", "--weights",
                                  kWeights};
    args.insert(args.end(), flags.begin(), flags.end());
    const ProcessResult r = RunProcess(args);
    EXPECT_EQ(r.exit_code, 1);
    EXPECT_NE(r.output.find(expected), std::string::npos) << r.output;
  }
}

TEST(CodiffRun, UnknownMethodIsAnError) {
  const ProcessResult r = RunProcess({kCodiff, "run", kScenarios + "/intersection.yaml",
                                      "--weights", kWeights, "--methods", "late,xfuse"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find(
                "'methods': expected none | late | late-mc | early | fcooper | fcooper-mc | "
                "attfuse | coalign | v2vnet | v2xvit | codiff | codiff-latent | codiff-base, got "
                "'xfuse'"),
            std::string::npos)
      << r.output;
}

TEST(CodiffCalibBench, GroundTruthBoxesCalibrate) {
  const ProcessResult r =
      RunProcess({kCodiff, "calib-bench", "--scenario", kScenarios + "/intersection.yaml",
                  "--frames", "4", "--sigmas", "0.4", "--boxes", "gt"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("gt-jitter  0.40 pcm"), std::string::npos) << r.output;
}

// --min-matches reaches PCM: no frame shares 1000 objects, so every sender falls back to the
// pose it sent, while the default calibrates most of them.
TEST(CodiffCalibBench, MinMatchesIsPcmsThreshold) {
  const auto fallback_of_pcm = [](const std::string& min_matches) {
    const std::string out = Temp("calib_min_matches_" + min_matches);
    std::vector<std::string> args{
        kCodiff,    "calib-bench", "--scenario", kScenarios + "/intersection.yaml",
        "--frames", "4",           "--sigmas",   "0.4",
        "--boxes",  "gt",          "--out",      out};
    if (!min_matches.empty()) args.insert(args.end(), {"--min-matches", min_matches});
    const ProcessResult r = RunProcess(args);
    EXPECT_EQ(r.exit_code, 0) << r.output;
    const nlohmann::json report = nlohmann::json::parse(ReadFileOrThrow(out + ".json"));
    for (const nlohmann::json& row : report["rows"]) {
      if (row["aligner"] == "pcm") return row["fallback_rate"].get<double>();
    }
    ADD_FAILURE() << "no pcm row";
    return -1.0;
  };
  EXPECT_LT(fallback_of_pcm(""), 0.5);
  EXPECT_EQ(fallback_of_pcm("1000"), 1.0);
  const ProcessResult bad = RunProcess({kCodiff, "calib-bench", "--min-matches", "0"});
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("--min-matches: expected an integer >= 1, got 0"), std::string::npos)
      << bad.output;
}

// A delay of 3 frames: ticks 0, 5 and 10 are studied, 5 and 10 with the senders' boxes and
// poses of ticks 2 and 7 (scanned as history). Without pose noise the received relative pose is
// exactly the true one of the ego at t and the sender at t - 3 (a sender's pose of t would be
// metres off: the vehicles drive).
TEST(CodiffCalibBench, DelayedSendersAreMeasuredAgainstTheirPoseOfThen) {
  const std::string out = Temp("calib_delay");
  const ProcessResult r = RunProcess(
      {kCodiff, "calib-bench", "--scenario", kScenarios + "/intersection.yaml", "--frames", "11",
       "--scan-every", "5", "--sigmas", "0", "--boxes", "gt", "--delay", "300", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("senders delayed 3 frames (300 ms)"), std::string::npos) << r.output;
  const nlohmann::json report = nlohmann::json::parse(ReadFileOrThrow(out + ".json"));
  int rows = 0;
  for (const nlohmann::json& row : report["rows"]) {
    if (row["aligner"] != "none") continue;
    ++rows;
    EXPECT_EQ(row["senders"].get<int>(), 4);
    EXPECT_LT(row["before_median_m"].get<double>(), 1e-9);
    EXPECT_LT(row["before_p95_deg"].get<double>(), 1e-9);
  }
  EXPECT_EQ(rows, 1);
}

}  // namespace
}  // namespace codiff
