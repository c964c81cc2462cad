#pragma once
// Golden outputs: a command's JSON compared, value by value, with the one recorded in
// tests/golden/expected/. Numbers must be identical to the last bit; only keys that hold wall
// time (kTimingKeys) are left out, since they are the one thing a run does not reproduce.
//
// Recording: CODIFF_GOLDEN_RECORD=1 ctest --test-dir build -R golden writes the expected files
// anew instead of comparing; a change that means to move the numbers records them in a commit
// of its own and says why.
#include <gtest/gtest.h>

#include <cstdlib>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <utility>

#include "../tools/cli_support.h"
#include "sim/base/files.h"

namespace codiff::golden {

inline const std::string kGoldenDir = std::string(CODIFF_SOURCE_DIR) + "/tests/golden";

/// Keys whose values are wall time (ms per frame, seconds per job), which no run reproduces.
inline const std::set<std::string> kTimingKeys{"fuse_ms",     "calibrate_ms", "seconds",
                                               "job_seconds", "milliseconds", "wall_s"};

inline bool Recording() {
  const char* record = std::getenv("CODIFF_GOLDEN_RECORD");
  return record != nullptr && std::string(record) == "1";
}

/// `text` with the checkout's and the scratch folder's paths as <src> and <tmp>: a fresh clone
/// elsewhere writes the same golden.
inline std::string Portable(std::string text) {
  for (const auto& [from, to] : {std::pair<std::string, std::string>{CODIFF_SOURCE_DIR, "<src>"},
                                 {::testing::TempDir(), "<tmp>/"}}) {
    for (std::size_t at = text.find(from); !from.empty() && at != std::string::npos;
         at = text.find(from, at + to.size())) {
      text.replace(at, from.size(), to);
    }
  }
  return text;
}

/// `actual` without its timing keys, at any depth, its paths Portable.
inline nlohmann::json WithoutTiming(const nlohmann::json& actual) {
  if (actual.is_string()) return Portable(actual.get<std::string>());
  if (actual.is_object()) {
    nlohmann::json out = nlohmann::json::object();
    for (const auto& [key, value] : actual.items()) {
      if (kTimingKeys.count(key) == 0) out[key] = WithoutTiming(value);
    }
    return out;
  }
  if (actual.is_array()) {
    nlohmann::json out = nlohmann::json::array();
    for (const nlohmann::json& value : actual) out.push_back(WithoutTiming(value));
    return out;
  }
  return actual;
}

/// Adds a failure for each value of `actual` that differs from `expected`, named by its path
/// (at most `budget` of them, so that one shifted list does not print thousands).
inline void ExpectSame(const nlohmann::json& expected, const nlohmann::json& actual,
                       const std::string& path, int* budget) {
  if (*budget <= 0) return;
  if (expected.is_object() && actual.is_object()) {
    for (const auto& [key, value] : expected.items()) {
      if (!actual.contains(key)) {
        ADD_FAILURE() << path << "." << key << ": missing";
        --*budget;
        continue;
      }
      ExpectSame(value, actual[key], path + "." + key, budget);
    }
    for (const auto& [key, value] : actual.items()) {
      if (!expected.contains(key) && (*budget)-- > 0) {
        ADD_FAILURE() << path << "." << key << ": not in the golden output";
      }
    }
    return;
  }
  if (expected.is_array() && actual.is_array() && expected.size() == actual.size()) {
    for (std::size_t i = 0; i < expected.size(); ++i) {
      ExpectSame(expected[i], actual[i], path + "[" + std::to_string(i) + "]", budget);
    }
    return;
  }
  if (expected != actual) {
    ADD_FAILURE() << path << ": expected " << expected.dump() << ", got " << actual.dump();
    --*budget;
  }
}

/// Compares `actual` (less timing) with tests/golden/expected/NAME, or records it there.
inline void CompareWithGolden(const std::string& name, const nlohmann::json& actual) {
  const std::string file = kGoldenDir + "/expected/" + name;
  const nlohmann::json kept = WithoutTiming(actual);
  if (Recording()) {
    WriteFileAtomically(file, kept.dump(1) + "\n");
    GTEST_SKIP() << "recorded " << file;
  }
  const nlohmann::json expected = nlohmann::json::parse(ReadFileOrThrow(file));
  int budget = 20;
  ExpectSame(expected, kept, name, &budget);
}

/// Compares a text output (a CSV without timing) with tests/golden/expected/NAME, or records it.
inline void CompareTextWithGolden(const std::string& name, const std::string& actual) {
  const std::string file = kGoldenDir + "/expected/" + name;
  if (Recording()) {
    WriteFileAtomically(file, Portable(actual));
    GTEST_SKIP() << "recorded " << file;
  }
  EXPECT_EQ(ReadFileOrThrow(file), Portable(actual)) << name;
}

}  // namespace codiff::golden
