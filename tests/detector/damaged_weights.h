#pragma once
// A weights or checkpoint file whose zip is whole but whose TorchScript source is damaged: the
// first module's "class Module(" becomes "cl@ss Module(". libtorch finds every record and fails
// compiling that one with a torch::jit::ErrorReport, which is not a c10::Error: a reader that
// catches only c10::Error lets it escape as an internal error that names no file.
#include <functional>
#include <stdexcept>
#include <string>

#include "sim/base/error.h"
#include "sim/base/files.h"

namespace codiff::testing_weights {

/// Writes `to`, a copy of `from` with its TorchScript source damaged.
inline void WriteWithDamagedTorchScript(const std::string& from, const std::string& to) {
  std::string bytes = ReadFileOrThrow(from);
  const std::size_t at = bytes.find("class Module(");
  if (at == std::string::npos) {
    throw std::runtime_error(from + ": holds no stored TorchScript source to damage");
  }
  bytes.replace(at, 5, "cl@ss");
  WriteFileAtomically(to, bytes);
}

/// The message of the codiff::Error `load` throws, or "loaded" (any other exception escapes).
inline std::string ErrorOf(const std::function<void()>& load) {
  try {
    load();
  } catch (const Error& e) {
    return e.what();
  }
  return "loaded";
}

}  // namespace codiff::testing_weights
