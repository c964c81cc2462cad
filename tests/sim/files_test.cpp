#include "sim/base/files.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "sim/base/error.h"

namespace codiff {
namespace {
namespace fs = std::filesystem;

std::string FreshDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("codiff_files_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

TEST(WriteFilesTogether, WritesEveryFileAndMakesTheirFolders) {
  const std::string dir = FreshDir("all");
  WriteFilesTogether({{dir + "/a.json", "{}"}, {dir + "/pictures/b.png", "PNG"}});
  EXPECT_EQ(ReadFileOrThrow(dir + "/a.json"), "{}");
  EXPECT_EQ(ReadFileOrThrow(dir + "/pictures/b.png"), "PNG");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 2);
}

TEST(WriteFilesTogether, AFailureReplacesNoneAndLeavesNoTemporaries) {
  const std::string dir = FreshDir("none");
  std::ofstream(dir + "/a.json") << "old";
  std::ofstream(dir + "/not_a_folder") << "x";
  try {
    WriteFilesTogether({{dir + "/a.json", "new"}, {dir + "/not_a_folder/b.png", "PNG"}});
    FAIL() << "wrote under a regular file";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(dir + "/not_a_folder/b.png"), std::string::npos)
        << e.what();
  }
  EXPECT_EQ(ReadFileOrThrow(dir + "/a.json"), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 2);
}

}  // namespace
}  // namespace codiff
