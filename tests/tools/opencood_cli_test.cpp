// `codiff eval --opencood`: what OpenCOOD's inference saves on a `codiff simulate` split, written
// by tests/tools/opencood_npy.py (numpy, OpenCOOD's conventions re-implemented there from its
// code, never from codiff's), scored by codiff. The split holds two scenarios (intersection with
// its RSU "-1", which OpenCOOD must not take for the ego; spider's many headings), so that the
// sample order crosses a scenario boundary.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "cli_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"

namespace codiff {
namespace {
namespace fs = std::filesystem;

const std::string kCodiff = testing_cli::Codiff();
const std::string kScript = std::string(CODIFF_SOURCE_DIR) + "/tests/tools/opencood_npy.py";

std::string Temp(const std::string& name) {
  return testing_cli::TempIn("codiff_opencood_cli_test", name);
}

// A small test split of two scenarios, one folder per test (ctest runs them in parallel).
std::string Split(const std::string& name) {
  const std::string out = Temp("data_" + name);
  fs::remove_all(out);
  for (const auto& [scenario, frames] : {std::pair{"intersection", "3"}, {"spider", "2"}}) {
    const ProcessResult r =
        RunProcess({kCodiff, "simulate", testing_cli::kScenarios + "/" + scenario + ".yaml",
                    "--out", out, "--frames", frames, "--split", "test", "--binary-pcd"});
    EXPECT_EQ(r.exit_code, 0) << r.output;
  }
  return out + "/test";
}

// OpenCOOD's files for `split` in mode `mode` (see the script), in a folder beside the split.
std::string Npy(const std::string& split, const std::string& mode) {
  const std::string out = split + "_npy_" + mode;
  fs::remove_all(out);
  const ProcessResult r = RunProcess({CODIFF_NUMPY_PYTHON, kScript, split, out, mode});
  EXPECT_EQ(r.exit_code, 0) << r.output;
  return out;
}

ProcessResult Eval(const std::string& npy, const std::string& split,
                   const std::vector<std::string>& more = {}) {
  std::vector<std::string> argv{kCodiff, "eval", "--opencood", npy, "--dataset", split};
  argv.insert(argv.end(), more.begin(), more.end());
  return RunProcess(argv);
}

double Ap(const std::string& prefix, double iou) {
  const nlohmann::json j = nlohmann::json::parse(ReadFileOrThrow(prefix + ".json"));
  for (const auto& row : j.at("rows")) {
    if (row.at("bucket") == "all" && row.at("iou").get<double>() == iou) {
      return row.at("ap").get<double>();
    }
  }
  ADD_FAILURE() << "no AP row";
  return -1;
}

// codiff failed with a message that starts so.
void ExpectFailureStartingWith(const ProcessResult& r, const std::string& message) {
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output.rfind("codiff: error: " + message, 0), 0u) << r.output;
}

TEST(CodiffEvalOpenCood, PerfectPredictionsScoreOneInTheScriptsSampleOrder) {
  const std::string split = Split("perfect");
  const std::string npy = Npy(split, "perfect");
  const std::string out = Temp("perfect");
  const ProcessResult r = Eval(npy, split, {"--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find(": 5 samples of 2 scenarios, scored"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("5 are the ego's own vehicle"), std::string::npos) << r.output;
  for (const double iou : {0.3, 0.5, 0.7}) EXPECT_EQ(Ap(out, iou), 1.0) << iou;
  // The mapping codiff used is the script's, sample by sample.
  const nlohmann::json j = nlohmann::json::parse(ReadFileOrThrow(out + ".json"));
  std::ostringstream codiff_order;
  for (const auto& s : j.at("opencood").at("sample_frames")) {
    codiff_order << s.at("index").get<int>() << ' ' << s.at("scenario").get<std::string>() << ' '
                 << s.at("ego").get<int>() << ' ' << s.at("stamp").get<std::string>() << '\n';
  }
  EXPECT_EQ(codiff_order.str(), ReadFileOrThrow(npy + "/samples.txt"));
  EXPECT_NE(codiff_order.str().find("4 spider 0 000001"), std::string::npos);
  // OpenCOOD's older ground-truth name reads the same.
  const ProcessResult legacy = Eval(Npy(split, "legacy_gt"), split, {"--out", out + "_legacy"});
  ASSERT_EQ(legacy.exit_code, 0) << legacy.output;
  EXPECT_EQ(Ap(out + "_legacy", 0.5), 1.0);
}

TEST(CodiffEvalOpenCood, UnscoredFilesNeedLocalSorting) {
  const std::string split = Split("unscored");
  const std::string npy = Npy(split, "unscored");
  const ProcessResult global = Eval(npy, split);
  EXPECT_EQ(global.exit_code, 1);
  EXPECT_EQ(global.output, "codiff: error: " + npy +
                               ": no %04d_score.npy files (OpenCOOD saves none): global sorting "
                               "ranks the boxes of all samples by score; add the line of "
                               "docs/opencood.md to inference.py, or use --sorting local (each "
                               "file lists its boxes by descending score)\n");
  const std::string out = Temp("unscored");
  const ProcessResult local = Eval(npy, split, {"--sorting", "local", "--out", out});
  ASSERT_EQ(local.exit_code, 0) << local.output;
  EXPECT_NE(local.output.find("unscored: each sample's boxes ranked in file order"),
            std::string::npos);
  EXPECT_EQ(Ap(out, 0.7), 1.0);
  // One score file gone of five: refused, naming the pred file without it.
  const std::string scored = Npy(split, "perfect");
  fs::remove(scored + "/0003_score.npy");
  const ProcessResult partial = Eval(scored, split);
  EXPECT_EQ(partial.exit_code, 1);
  EXPECT_EQ(partial.output, "codiff: error: " + scored +
                                "/0003_pred.npy: no _score.npy beside it, while 4 samples have "
                                "theirs: a run of another OpenCOOD?\n");
}

TEST(CodiffEvalOpenCood, AWrongOrderFailsTheGroundTruthCheck) {
  const std::string split = Split("shifted");
  const std::string npy = Npy(split, "shifted");
  const ProcessResult r = Eval(npy, split);
  ExpectFailureStartingWith(r, npy +
                                   "/0000_gt.npy: sample 0 (intersection, ego 0, 000000): "
                                   "ground-truth box 0 centred near");
  EXPECT_NE(r.output.find("is no box of the testbed's ground truth of that frame"),
            std::string::npos);
  EXPECT_EQ(r.output.find('\n'), r.output.size() - 1);
}

TEST(CodiffEvalOpenCood, YFlippedPredictionsScoreBadlyAndMirroredOnesAreRefused) {
  const std::string split = Split("flip");
  const std::string out = Temp("yflip");
  const ProcessResult r = Eval(Npy(split, "yflip"), split, {"--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_LT(Ap(out, 0.5), 0.2);
  const std::string mirrored = Npy(split, "mirrored");
  ExpectFailureStartingWith(Eval(mirrored, split),
                            mirrored +
                                "/0000_pred.npy: sample 0 (intersection, ego 0, 000000): box 0: "
                                "corners of the other handedness");
}

TEST(CodiffEvalOpenCood, HostileFilesGiveOneLine) {
  const std::string split = Split("hostile");
  const std::string nan = Npy(split, "nan");
  const ProcessResult r = Eval(nan, split);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: " + nan +
                          "/0001_pred.npy: element [0, 5, 1] is nan: expected finite numbers\n");
  const std::string npy = Npy(split, "perfect");
  WriteFileAtomically(npy + "/0002_pred.npy", "not numpy");
  const ProcessResult bad = Eval(npy, split);
  EXPECT_EQ(bad.output, "codiff: error: " + npy +
                            "/0002_pred.npy: not a .npy file (expected the magic \\x93NUMPY at "
                            "its start)\n");
  fs::remove(npy + "/0002_pred.npy");
  const ProcessResult missing = Eval(npy, split);
  EXPECT_EQ(missing.output, "codiff: error: " + npy +
                                "/0002_pred.npy: missing (sample 2 "
                                "(intersection, ego 0, 000002); OpenCOOD's loader finds 5 samples "
                                "in " +
                                split + ")\n");
  fs::copy_file(npy + "/0001_pred.npy", npy + "/0002_pred.npy");
  fs::copy_file(npy + "/0001_gt.npy", npy + "/0007_gt.npy");
  const ProcessResult extra = Eval(npy, split);
  EXPECT_EQ(extra.output, "codiff: error: " + npy +
                              ": files of sample 7, but OpenCOOD's loader "
                              "finds 5 samples in " +
                              split +
                              ": results of another split or "
                              "dataset?\n");
  const ProcessResult both = RunProcess({kCodiff, "eval", "--opencood", npy});
  EXPECT_EQ(both.output,
            "codiff: error: expected --detections FILE --gt FILE, or --opencood NPY_DIR "
            "--dataset SPLIT_DIR (OpenCOOD's saved results on a dataset split)\n");
}

}  // namespace
}  // namespace codiff
