// Every table of `codiff paper --quick` (label paper, a few minutes), as recorded before the
// run specification was moved into the library: paper.json less wall time
// (golden_support.h), on the weights kept in tests/golden/models (CODIFF_MODELS_DIR).
#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "golden_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"

namespace codiff {
namespace {

namespace fs = std::filesystem;

TEST(GoldenPaper, EveryTableOfTheQuickStudyIsAsRecorded) {
  ASSERT_EQ(setenv("CODIFF_MODELS_DIR", (golden::kGoldenDir + "/models").c_str(), 1), 0);
  const std::string out = testing_cli::TempIn("golden_paper_test", "quick");
  fs::remove_all(out);
  const ProcessResult r = RunProcess({testing_cli::Codiff(), "paper", "--quick", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  golden::CompareWithGolden("paper.json",
                            nlohmann::json::parse(ReadFileOrThrow(out + "/paper.json")));
}

}  // namespace
}  // namespace codiff
