#pragma once
// What the CLI tests share: the codiff binary under test, the shipped scenarios, a scratch folder
// per test binary and a folder's files read whole.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>

#include "sim/base/files.h"

namespace codiff::testing_cli {

/// The codiff binary; $CODIFF_CLI runs the suite against another build (e.g. an older binary, to
/// see a test fail).
inline std::string Codiff() {
  const char* other = std::getenv("CODIFF_CLI");
  return other != nullptr ? std::string(other) : std::string(CODIFF_BINARY_DIR) + "/codiff";
}

inline const std::string kScenarios = std::string(CODIFF_SOURCE_DIR) + "/scenarios";

/// `name` inside this test binary's scratch folder `folder` (created), under a folder of this
/// build tree's own, so that two checkouts' suites running at once do not share files.
inline std::string TempIn(const std::string& folder, const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/codiff_" +
                          std::to_string(codiff::Fnv1a(CODIFF_BINARY_DIR) % 1000000007ULL) + "/" +
                          folder;
  std::filesystem::create_directories(dir);
  return dir + "/" + name;
}

/// Every regular file under `root`, by relative path, with its bytes.
inline std::map<std::string, std::string> Tree(const std::string& root) {
  namespace fs = std::filesystem;
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (entry.is_regular_file()) {
      files[fs::relative(entry.path(), root).string()] = ReadFileOrThrow(entry.path().string());
    }
  }
  return files;
}

}  // namespace codiff::testing_cli
