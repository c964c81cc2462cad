#pragma once
// Shared by the libFuzzer targets: runs one parser on the fuzzer's bytes and holds it to the
// project's error contract — bad input may only throw codiff::Error, and the message names the
// file. Anything else (another exception type, a crash, a sanitizer report, a leak, a hang) is a
// finding: libFuzzer stops and writes the input as an artifact.

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "sim/base/error.h"

namespace codiff::fuzz {

/// Calls `parse(text)`; aborts if it throws a codiff::Error whose message does not name `name`.
template <typename Parse>
int RunParser(const std::uint8_t* data, std::size_t size, const std::string& name, Parse parse) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    parse(text);
  } catch (const Error& e) {
    if (std::string(e.what()).find(name) == std::string::npos) {
      std::fprintf(stderr, "error message does not name '%s': %s\n", name.c_str(), e.what());
      std::abort();
    }
  }
  return 0;
}

/// Aborts with `what` when `ok` is false (a property the fuzzed code must keep).
inline void Check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "property violated: %s\n", what);
    std::abort();
  }
}

}  // namespace codiff::fuzz
