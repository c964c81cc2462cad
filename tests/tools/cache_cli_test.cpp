// `codiff cache` and `codiff train --cache` as a user meets them: a build prints what it cost
// and keeps what is there when run again, check names a damaged record, and training reads the
// cache, refusing settings the cache fixes and delays its frames cannot serve.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <sstream>
#include <string>

#include "sim/base/files.h"
#include "sim/base/process.h"
#include "tests/tools/cli_support.h"

namespace codiff {
namespace {

namespace fs = std::filesystem;
using testing_cli::kScenarios;
const std::string kCodiff = testing_cli::Codiff();

std::string Temp(const std::string& name) {
  return testing_cli::TempIn("codiff_cache_cli_test", name);
}

bool Has(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(CodiffCache, BuildKeepsWhatIsThereAndTrainingReadsIt) {
  const std::string dir = Temp("cache");
  fs::remove_all(dir);
  const std::vector<std::string> build{kCodiff,
                                       "cache",
                                       "build",
                                       "--scenario",
                                       kScenarios + "/intersection.yaml",
                                       "--out",
                                       dir,
                                       "--episodes",
                                       "1",
                                       "--episode-frames",
                                       "4",
                                       "--scan-every",
                                       "2"};
  ProcessResult r = RunProcess(build);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Has(r.output, "built 1 episodes, kept 0; built 2 frames")) << r.output;
  EXPECT_TRUE(Has(r.output, "MB per agent-frame")) << r.output;
  r = RunProcess(build);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Has(r.output, "built 0 episodes, kept 1")) << r.output;
  r = RunProcess({kCodiff, "cache", "check", dir});
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Has(r.output, "2 records in 1 episodes")) << r.output;
  EXPECT_TRUE(Has(r.output, "scan_every")) << r.output;

  const std::string out = Temp("trained");
  fs::remove_all(out);
  r = RunProcess({kCodiff, "train", "detector", "--cache", dir, "--out", out, "--steps", "2",
                  "--pool", "2", "--threads", "1"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Has(r.output, "from frame caches")) << r.output;
  EXPECT_TRUE(fs::is_regular_file(out + "/detector.pt"));

  // A chunk of a run: --minutes stops at the first step past it, with a checkpoint that
  // --resume goes on from.
  const std::string chunked = Temp("chunked");
  fs::remove_all(chunked);
  const std::vector<std::string> chunk{kCodiff, "train",     "detector", "--cache", dir,
                                       "--out", chunked,     "--steps",  "3",       "--pool",
                                       "2",     "--threads", "1"};
  std::vector<std::string> args = chunk;
  args.insert(args.end(), {"--minutes", "1e-6"});
  r = RunProcess(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Has(r.output, "stopped after --minutes 1e-06 at step 1 (checkpoint saved)"))
      << r.output;
  args = chunk;
  args.push_back("--resume");
  r = RunProcess(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string log = ReadFileOrThrow(chunked + "/log.csv");
  EXPECT_EQ(std::count(log.begin(), log.end(), '\n'), 4) << log;  // the header, steps 1-3

  r = RunProcess({kCodiff, "train", "detector", "--cache", dir, "--out", out, "--scan-every", "2"});
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Has(r.output, "--cache excludes --scan-every")) << r.output;
  r = RunProcess({kCodiff, "train", "detector", "--cache", dir, "--scenario",
                  kScenarios + "/intersection.yaml", "--out", out});
  EXPECT_EQ(r.output,
            "codiff: error: train detector: give one of --scenario FILE..., --data "
            "DIR... or --cache DIR...\n");
  r = RunProcess({kCodiff, "train", "fusion", "--method", "attfuse", "--cache", dir, "--delay-max",
                  "100", "--out", out, "--steps", "1"});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Has(r.output, dir + ": 0 history ticks per frame (--history 0); --delay-max 100 "
                                  "needs 1: build a cache with --history 1"))
      << r.output;

  // A damaged record is named by check, and never trained on.
  std::string file;
  for (const auto& e : fs::directory_iterator(dir + "/points")) file = e.path().string();
  std::string bytes = ReadFileOrThrow(file);
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x40);
  WriteFileAtomically(file, bytes);
  r = RunProcess({kCodiff, "cache", "check", dir});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_TRUE(Has(r.output, ": is damaged (checksum)")) << r.output;
  EXPECT_TRUE(Has(r.output, "1 damaged")) << r.output;
}

// Held-out frames score the detector or a fusion method as it trains; --patience stops a run
// that no longer gains.
TEST(CodiffCache, ValidationScoresTheModelAndPatienceStopsTheRun) {
  const auto build = [](const std::string& dir, const std::string& seed) {
    fs::remove_all(dir);
    return RunProcess({kCodiff, "cache", "build", "--scenario", kScenarios + "/intersection.yaml",
                       "--out", dir, "--episodes", "1", "--episode-frames", "4", "--scan-every",
                       "2", "--first-seed", seed});
  };
  const std::string train_dir = Temp("validation_train"), held_out = Temp("validation_held_out");
  ASSERT_EQ(build(train_dir, "1000").exit_code, 0);
  ASSERT_EQ(build(held_out, "9000").exit_code, 0);
  const std::string out = Temp("validated");
  fs::remove_all(out);
  const std::vector<std::string> train{
      kCodiff,     "train", "detector", "--cache", train_dir,          "--out", out, "--pool", "2",
      "--threads", "1",     "--steps",  "5",       "--validate-every", "1"};
  std::vector<std::string> args = train;
  args.insert(args.end(), {"--validate", held_out, "--patience", "1", "--min-gain", "1"});
  ProcessResult r = RunProcess(args);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // Step 1 is the first, so the best; step 2 cannot gain a whole AP point.
  EXPECT_TRUE(Has(r.output, "step 1: validation AP@0.5 ")) << r.output;
  EXPECT_TRUE(Has(r.output, "over 6 agent-frames")) << r.output;
  EXPECT_TRUE(Has(r.output, "stopped at step 2: 1 validations without a gain of 1 in AP@0.7"))
      << r.output;
  const std::string csv = ReadFileOrThrow(out + "/validation.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 3) << csv;
  EXPECT_EQ(csv.rfind("step,ap50,ap70,agent_frames,boxes,seconds\n1,", 0), 0u) << csv;
  std::istringstream rows(csv);
  std::string row;
  std::getline(rows, row);           // the header
  while (std::getline(rows, row)) {  // every row keeps its own scored frames, the first one too
    std::vector<std::string> fields;
    std::istringstream cells(row);
    for (std::string cell; std::getline(cells, cell, ',');) fields.push_back(cell);
    ASSERT_EQ(fields.size(), 6u) << row;
    EXPECT_EQ(fields[3], "6") << row;
  }
  EXPECT_TRUE(fs::is_regular_file(out + "/best.pt"));
  EXPECT_TRUE(fs::is_regular_file(out + "/validation.png"));

  // A fusion method validates as codiff run fuses: agent 0 the ego, one frame per tick.
  const std::string fused = Temp("validated_fusion");
  fs::remove_all(fused);
  r = RunProcess({kCodiff, "train", "fusion", "--method", "attfuse", "--cache", train_dir, "--out",
                  fused, "--pool", "2", "--threads", "1", "--steps", "1", "--validate", held_out,
                  "--validate-every", "1"});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(Has(r.output, "step 1: validation AP@0.5 ")) << r.output;
  EXPECT_TRUE(Has(r.output, "over 2 ego-frames")) << r.output;
  EXPECT_TRUE(fs::is_regular_file(fused + "/best.pt"));
  EXPECT_EQ(ReadFileOrThrow(fused + "/validation.csv").rfind("step,ap50,ap70,ego_frames,", 0), 0u);

  args = train;
  args.insert(args.end(), {"--validate", train_dir});
  r = RunProcess(args);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Has(r.output, "--validate " + train_dir +
                                ": episode intersection seed 1000 is one training draws too"))
      << r.output;
  args = train;
  args.insert(args.end(), {"--patience", "2"});
  r = RunProcess(args);
  EXPECT_EQ(r.output,
            "codiff: error: --patience: needs --validate DIR (the held-out frames it "
            "watches)\n");
}

TEST(CodiffCache, AFolderThatIsNoCacheIsNamed) {
  const std::string dir = Temp("not_a_cache");
  fs::create_directories(dir);
  const ProcessResult r = RunProcess({kCodiff, "cache", "check", dir});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: " + dir +
                          ": not a frame cache (no cache.json); build one with codiff cache "
                          "build\n");
}

}  // namespace
}  // namespace codiff
