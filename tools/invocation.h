#pragma once
// The command line a parsed subcommand stands for, so that an output can say how to make it
// again (paper.md echoes its `codiff paper ...`):
//
//   $ codiff paper --quick --out 'my run' --seeds 21,22
//   Invocation(*cmd) == "codiff paper --out 'my run' --quick --seeds 21,22"
//
// Every option given, none left at its default, in the order the subcommand defines them (the
// order given does not change a codiff parse); each word quoted for a POSIX shell where needed.

#include <CLI/CLI.hpp>
#include <algorithm>
#include <string>
#include <vector>

namespace codiff::tools {

/// `word` as a POSIX shell reads it back: as it is when it holds only characters no shell
/// treats specially, otherwise in single quotes (a ' inside as '\'').
inline std::string ShellQuoted(const std::string& word) {
  const bool plain = !word.empty() && word.find_first_not_of(
                                          "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                                          "0123456789_-+=/.,:@%") == std::string::npos;
  if (plain) return word;
  std::string quoted = "'";
  for (const char c : word) quoted += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return quoted + "'";
}

/// The words of one option as given: a flag's name; a list with a delimiter as one value; an
/// option of N values per use (expected(N)) with them; any other once per value.
inline std::vector<std::string> OptionWords(const CLI::Option& option) {
  std::string name;
  if (!option.get_positional()) {
    name = option.get_lnames().empty() ? "-" + option.get_snames().front()
                                       : "--" + option.get_lnames().front();
  }
  std::vector<std::string> words;
  const auto use = [&](std::vector<std::string> values) {
    if (!name.empty()) words.push_back(name);
    words.insert(words.end(), values.begin(), values.end());
  };
  const std::vector<std::string>& values = option.results();
  if (option.get_expected_max() == 0) {  // a flag
    words.push_back(option.as<bool>() ? name : name + "=false");
  } else if (option.get_delimiter() != '\0') {
    std::string joined;
    for (const std::string& v : values) {
      joined += (joined.empty() ? "" : std::string(1, option.get_delimiter())) + v;
    }
    use({joined});
  } else {
    const int n = option.get_expected_min();
    const std::size_t per_use = n > 1 && n == option.get_expected_max() ? n : 1;
    for (std::size_t i = 0; i < values.size(); i += per_use) {
      use({values.begin() + i, values.begin() + std::min(i + per_use, values.size())});
    }
  }
  return words;
}

/// "PROGRAM SUBCOMMAND" and every option of `subcommand` that was given, each word ShellQuoted.
inline std::string Invocation(const CLI::App& subcommand) {
  std::string line = subcommand.get_parent() != nullptr ? subcommand.get_parent()->get_name() : "";
  line += (line.empty() ? "" : " ") + subcommand.get_name();
  for (const CLI::Option* option :
       subcommand.get_options([](const CLI::Option* o) { return o->count() > 0; })) {
    for (const std::string& word : OptionWords(*option)) line += " " + ShellQuoted(word);
  }
  return line;
}

}  // namespace codiff::tools
