#pragma once
// The project's one error type. Library code throws codiff::Error for bad input (a scenario field,
// a file, a flag, a message from another agent); the CLI catches it at the edge, prints the
// one-line message and exits non-zero. Broken internal invariants are not errors: they abort.

#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace codiff {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

/// Builds an Error from streamable parts: `throw MakeError(path, ": field 'x': expected ", 3)`.
template <typename... Parts>
Error MakeError(Parts&&... parts) {
  std::ostringstream out;
  (out << ... << std::forward<Parts>(parts));
  return Error(out.str());
}

}  // namespace codiff
