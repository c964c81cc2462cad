// `codiff simulate` and `codiff eval` against hostile input: a dataset folder of another run,
// frames damaged on disk, duplicated frame ids, impossible ranges, a folder where a file prefix
// belongs. Each case gives one line naming the flag or file, exit 1, and no output.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "cli_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"

namespace codiff {
namespace {
namespace fs = std::filesystem;
using testing_cli::Tree;

const std::string kCodiff = testing_cli::Codiff();  // $CODIFF_CLI: another build
const std::string kScenarios = testing_cli::kScenarios;

std::string Temp(const std::string& name) {
  return testing_cli::TempIn("codiff_dataset_cli_test", name);
}

ProcessResult Simulate(const std::string& out, const std::vector<std::string>& more) {
  std::vector<std::string> argv{kCodiff, "simulate",    kScenarios + "/intersection.yaml",
                                "--out", out,           "--split",
                                "test",  "--binary-pcd"};
  argv.insert(argv.end(), more.begin(), more.end());
  return RunProcess(argv);
}

TEST(CodiffSimulate, AFolderOfAnotherSeedIsRefusedNotMixed) {
  const std::string out = Temp("mixed");
  fs::remove_all(out);
  ASSERT_EQ(Simulate(out, {"--frames", "2"}).exit_code, 0);
  const auto before = Tree(out);
  const ProcessResult r = Simulate(out, {"--frames", "3", "--seed", "5"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: " + out +
                          "/test/intersection: holds frames of seed 11, this run has seed 5; use "
                          "another --out or remove the folder\n");
  EXPECT_EQ(Tree(out), before);                                     // nothing written
  const ProcessResult extended = Simulate(out, {"--frames", "3"});  // more frames: fine
  EXPECT_EQ(extended.exit_code, 0) << extended.output;
}

TEST(CodiffSimulate, DamagedFramesAreWrittenAgainOnResume) {
  const std::string out = Temp("damaged");
  fs::remove_all(out);
  ASSERT_EQ(Simulate(out, {"--frames", "3"}).exit_code, 0);
  const auto whole = Tree(out);
  const std::string dir = out + "/test/intersection";
  fs::resize_file(dir + "/0/000001.pcd", fs::file_size(dir + "/0/000001.pcd") / 2);
  fs::remove(dir + "/-1/000002_points.bin");
  const ProcessResult r = Simulate(out, {"--frames", "3"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("frames 3 (2 written, 1 already complete)"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("2 frames found damaged on disk"), std::string::npos) << r.output;
  EXPECT_EQ(Tree(out), whole);  // the same bytes as the undamaged run, manifest included
}

// --- codiff eval ------------------------------------------------------------------------------

void WriteEvalFiles(const std::string& det, const std::string& gt, bool duplicate) {
  const std::string box = R"({"center": [10, 0, 0], "size": [4, 2, 1.5], "yaw": 0)";
  std::ofstream(gt) << R"({"frames": [{"id": "1", "boxes": [)" << box << "}]}]}";
  std::ofstream(det) << R"({"frames": [{"id": "1", "boxes": [)" << box << R"(, "score": 0.9}]})"
                     << (duplicate ? R"(, {"id": "1", "boxes": [)" + box + R"(, "score": 0.8}]})"
                                   : std::string())
                     << "]}";
}

// Each test has its own files: ctest runs the tests of this binary in parallel.
ProcessResult Eval(const std::string& name, const std::vector<std::string>& more) {
  const std::string det = Temp(name + "_det.json"), gt = Temp(name + "_gt.json");
  std::vector<std::string> argv{kCodiff, "eval", "--detections", det, "--gt", gt};
  argv.insert(argv.end(), more.begin(), more.end());
  return RunProcess(argv);
}

TEST(CodiffEval, ADuplicatedDetectionFrameIsAnError) {
  WriteEvalFiles(Temp("dup_det.json"), Temp("dup_gt.json"), true);
  const ProcessResult r = Eval("dup", {});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: " + Temp("dup_det.json") + ": frame '1' appears twice\n");
}

TEST(CodiffEval, ImpossibleRangesAndFolderPrefixesAreErrors) {
  WriteEvalFiles(Temp("range_det.json"), Temp("range_gt.json"), false);
  ASSERT_EQ(Eval("range", {"--range", "-48", "-48", "48", "48"}).exit_code, 0);
  for (const std::vector<std::string>& range :
       {std::vector<std::string>{"48", "-48", "-48", "48"}, {"-48", "nan", "48", "48"}}) {
    std::vector<std::string> flags{"--range"};
    flags.insert(flags.end(), range.begin(), range.end());
    const ProcessResult r = Eval("range", flags);
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_NE(r.output.find("codiff: error: --range: expected finite x_min y_min x_max y_max with "
                            "x_min < x_max and y_min < y_max"),
              std::string::npos)
        << r.output;
  }
  const std::string folder = Temp("results") + "/";
  const ProcessResult r = Eval("range", {"--out", folder});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output,
            "codiff: error: --out: expected a file prefix (writes PREFIX.json and "
            "PREFIX.csv), got the folder '" +
                folder + "'\n");
  EXPECT_FALSE(fs::exists(folder + ".json"));
}

}  // namespace
}  // namespace codiff
