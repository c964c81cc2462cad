// Attackers and the defence as a user meets them in `codiff run`: non-finite senders never crash
// the ego and are refused with their reason in the table and the JSON; a bad --attack fails with
// one line naming the field.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"

namespace codiff {
namespace {

const std::string kCodiff = testing_cli::Codiff();  // $CODIFF_CLI: another build
const std::string kScenario = std::string(CODIFF_SOURCE_DIR) + "/scenarios/intersection.yaml";

TEST(CodiffRunAttackers, NonFiniteSendersAreRefusedAndTheEgoGoesOn) {
  const std::string dir = testing::TempDir() + "/codiff_attackers_cli_test";
  std::filesystem::create_directories(dir);
  const std::string out = dir + "/nonfinite";
  const ProcessResult r = RunProcess({kCodiff,
                                      "run",
                                      kScenario,
                                      "--frames",
                                      "4",
                                      "--scan-every",
                                      "2",
                                      "--noise",
                                      "0.2",
                                      "--aligners",
                                      "none",
                                      "--methods",
                                      "none,late,early",
                                      "--threads",
                                      "1",
                                      "--attack",
                                      "{agents: [1], kind: nonfinite, field: points}",
                                      "--attack",
                                      "{agents: [-1], kind: nonfinite, field: pose, value: inf}",
                                      "--out",
                                      out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("non-finite points 2"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("non-finite pose 2"), std::string::npos) << r.output;
  const nlohmann::json report = nlohmann::json::parse(ReadFileOrThrow(out + ".json"));
  int checked = 0;
  for (const nlohmann::json& row : report["rows"]) {
    if (row["method"] == "none") continue;
    EXPECT_EQ(row["defence"]["attacked_messages"], 4) << row.dump();
    EXPECT_EQ(row["defence"]["attacked_rejected"], 4) << row.dump();
    EXPECT_EQ(row["defence"]["honest_messages"], 0) << row.dump();
    EXPECT_GE(row["ap50"].get<double>(), 0.0);
    ++checked;
  }
  EXPECT_EQ(checked, 2);
}

TEST(CodiffRunAttackers, ABadAttackFailsWithOneLineNamingTheField) {
  const ProcessResult range = RunProcess({kCodiff, "run", kScenario, "--frames", "2", "--attack",
                                          "{agents: [1], kind: ghost, count: 0}"});
  EXPECT_EQ(range.exit_code, 1);
  EXPECT_EQ(range.output, "codiff: error: " + kScenario +
                              ": 'channel.attackers[0].count': expected 1..100 spoofed vehicles\n");
  const ProcessResult key = RunProcess({kCodiff, "run", kScenario, "--frames", "2", "--attack",
                                        "{agents: [1], kind: ghost, power: 3}"});
  EXPECT_EQ(key.exit_code, 1);
  EXPECT_NE(key.output.find("--attack '{agents: [1], kind: ghost, power: 3}'"), std::string::npos)
      << key.output;
  EXPECT_NE(key.output.find("unknown key 'power'"), std::string::npos) << key.output;
}

}  // namespace
}  // namespace codiff
