#pragma once
// Flag checks for the codiff CLI, in the project's error style. CLI11 reports a failed check as
// "<flag>: <message>", and main() prints it as one line:
//
//   cmd->add_option("--frames", flags->frames, "ticks")->check(tools::IntAtLeast(1));
//   $ codiff traffic s.yaml --frames 0
//   codiff: error: --frames: expected an integer >= 1, got 0
//
// (CLI11's own PositiveNumber / NonNegativeNumber print "Value 0 not in range 0.000000 to
// 1797693...", and NONNEGATIVE in the help of flags that reject 0.) Each check parses the text
// itself, so a non-number is reported the same way; the help shows the check's name as the type
// (INT:POSITIVE, INT:NONNEGATIVE, FLOAT:POSITIVE, TEXT:{a,b,c}).

#include <CLI/CLI.hpp>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "sim/base/config_io.h"
#include "sim/base/error.h"

namespace codiff::tools {

/// An integer in [min, max]: "expected an integer >= 1, got 0". A max at (or one below) the
/// largest int or int64 counts as no bound in the help (POSITIVE, NONNEGATIVE, INT >= N).
inline CLI::Validator IntInRange(std::int64_t min, std::int64_t max) {
  const bool bounded =
      max < std::numeric_limits<int>::max() - 1 ||
      (max > std::numeric_limits<int>::max() && max < std::numeric_limits<std::int64_t>::max());
  const std::string range = std::to_string(min) + ".." + std::to_string(max);
  const std::string name = bounded    ? "INT in " + range
                           : min == 1 ? "POSITIVE"
                           : min == 0 ? "NONNEGATIVE"
                                      : "INT >= " + std::to_string(min);
  return CLI::Validator(
      [min, max, bounded, range](std::string& text) -> std::string {
        char* end = nullptr;
        errno = 0;
        const long long value = std::strtoll(text.c_str(), &end, 10);
        const bool whole = !text.empty() && *end == '\0';
        const bool parsed = whole && errno != ERANGE;
        if (parsed && value >= min && value <= max) return "";
        const bool too_big = whole && value > 0 && (errno == ERANGE || value > max);
        const std::string want = bounded   ? "in " + range
                                 : too_big ? "<= " + std::to_string(max)
                                           : ">= " + std::to_string(min);
        return "expected an integer " + want + ", got " + (text.empty() ? "''" : text);
      },
      name);
}

/// An integer >= min that fits an int.
inline CLI::Validator IntAtLeast(std::int64_t min) {
  return IntInRange(min, std::numeric_limits<int>::max());
}

/// A seed: an integer >= 0 that fits an int64.
inline CLI::Validator Seed() { return IntInRange(0, std::numeric_limits<std::int64_t>::max()); }

/// A finite number > 0 (or >= 0 when `zero_ok`): "expected a number > 0, got -1".
inline CLI::Validator RealAbove(bool zero_ok) {
  const std::string want = zero_ok ? ">= 0" : "> 0";
  return CLI::Validator(
      [zero_ok, want](std::string& text) -> std::string {
        char* end = nullptr;
        const double value = std::strtod(text.c_str(), &end);
        const bool parsed = !text.empty() && *end == '\0' && std::isfinite(value);
        if (!parsed || value < 0 || (!zero_ok && value == 0)) {
          return "expected a number " + want + ", got " + (text.empty() ? "''" : text);
        }
        return "";
      },
      zero_ok ? "NONNEGATIVE" : "POSITIVE");
}
inline CLI::Validator PositiveReal() { return RealAbove(false); }
inline CLI::Validator NonNegativeReal() { return RealAbove(true); }

/// One of `allowed`: "expected gt | detector | both, got 'x'".
inline CLI::Validator OneOf(const std::vector<std::string>& allowed) {
  std::string list;
  std::string braces;
  for (const std::string& a : allowed) {
    list += (list.empty() ? "" : " | ") + a;
    braces += (braces.empty() ? "" : ",") + a;
  }
  return CLI::Validator(
      [allowed, list](std::string& text) -> std::string {
        for (const std::string& a : allowed) {
          if (text == a) return "";
        }
        return "expected " + list + ", got '" + text + "'";
      },
      "{" + braces + "}");
}

/// A flag naming a value of an enum that has a config::EnumTable (sim/config_io.h), parsed here
/// into the enum: "expected capture | arrival, got 'x'". Use with ->transform().
template <class E>
CLI::Validator Named() {
  std::string braces;
  for (const auto& [value, name] : config::EnumTable<E>::kNames) {
    braces += (braces.empty() ? "" : ",") + std::string(name);
  }
  return CLI::Validator(
      [](std::string& text) -> std::string {
        const std::optional<E> value = config::EnumFromName<E>(text);
        if (!value) return "expected " + config::EnumChoices<E>() + ", got '" + text + "'";
        text = std::to_string(static_cast<int>(*value));  // CLI11 reads an enum as its number
        return "";
      },
      "{" + braces + "}");
}

/// A flag that sets `field` when given and leaves it unset otherwise ("the scenario's").
template <class T>
CLI::Option* AddOptional(CLI::App* cmd, const std::string& name, std::optional<T>* field,
                         const std::string& help) {
  return cmd->add_option_function<T>(
      name, [field](const T& value) { *field = value; }, help);
}

/// A benchmark program's main: parses `app`'s flags (help and flag errors as CLI11 prints them),
/// then runs `body`; anything it throws is one line "NAME: error: what" on stderr and exit 1.
///   int main(int argc, char** argv) { ...; return RunBench(app, argc, argv, [&] { ... }); }
template <class Body>
int RunBench(CLI::App& app, int argc, char** argv, Body&& body) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    body();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: error: %s\n", app.get_name().c_str(), e.what());
    return 1;
  }
  return 0;
}

}  // namespace codiff::tools
