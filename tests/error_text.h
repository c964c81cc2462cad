#pragma once
// The tests' way to read an error: what `call` throws as codiff::Error, or `otherwise` when it
// returns. Each test file wraps it once for the reader it checks:
//
//   std::string ErrorOf(const std::string& bytes) {
//     return ErrorText([&] { ParseNpy(bytes, "f.npy"); }, "");
//   }
#include <string>
#include <utility>

#include "sim/base/error.h"

namespace codiff {

template <class Call>
std::string ErrorText(Call&& call, const std::string& otherwise = "no error") {
  try {
    std::forward<Call>(call)();
  } catch (const Error& e) {
    return e.what();
  }
  return otherwise;
}

}  // namespace codiff
