#include "sim/base/config_io.h"

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>

namespace codiff::config {

YamlReader::YamlReader(const YAML::Node& node, std::string file, std::string path, bool overlay)
    : node_(node), file_(std::move(file)), path_(std::move(path)), overlay_(overlay) {
  if (!node_.IsMap()) {
    throw MakeError(Where(node_), "'", path_.empty() ? "<top level>" : path_,
                    "': expected a mapping of keys to values");
  }
  CheckKeys(node_, path_);
}

namespace {

// "<file>:<line>: " of a node, or "<file>: " when yaml-cpp has no position for it.
std::string Where(const std::string& file, const YAML::Node& node) {
  const YAML::Mark mark = node.Mark();
  if (mark.line < 0) return file + ": ";
  return file + ":" + std::to_string(mark.line + 1) + ": ";
}

// A key of the mapping at `path` as text; YAML allows lists and mappings as keys ("? [a, b]: 1",
// "{[1]: 2}"), a config has names.
std::string KeyText(const YAML::Node& key, const std::string& file, const std::string& path) {
  if (!key.IsScalar()) {
    throw MakeError(Where(file, key), "'", path.empty() ? "<top level>" : path,
                    "': keys must be names, got a list or mapping as a key");
  }
  return key.Scalar();
}

}  // namespace

void RejectRepeatedKeys(const YAML::Node& map, const std::string& file, const std::string& path) {
  std::map<std::string, int> first_line;
  for (const auto& entry : map) {
    const std::string key = KeyText(entry.first, file, path);
    const auto [it, inserted] = first_line.emplace(key, entry.first.Mark().line + 1);
    if (!inserted) {
      throw MakeError(Where(file, entry.first), "duplicate key '",
                      path.empty() ? key : path + "." + key, "' (first on line ", it->second, ")");
    }
  }
}

void YamlReader::CheckKeys(const YAML::Node& map, const std::string& path) const {
  RejectRepeatedKeys(map, file_, path);
}

void YamlReader::Finish() const {
  const std::set<std::string> known(known_.begin(), known_.end());
  for (const auto& entry : node_) {
    const std::string key = KeyOf(entry.first, path_);
    if (known.count(key) == 0) {
      std::string allowed;
      for (const auto& name : known_) allowed += (allowed.empty() ? "" : ", ") + name;
      throw MakeError(Where(entry.first), "unknown key '", Join(key.c_str()),
                      "' (allowed here: ", allowed, ")");
    }
  }
}

std::string YamlReader::KeyOf(const YAML::Node& key, const std::string& path) const {
  return KeyText(key, file_, path);
}

std::string YamlReader::Where(const YAML::Node& node) const { return config::Where(file_, node); }

namespace {
std::string Text(const YAML::Node& node) {
  return node.IsScalar() ? "'" + node.Scalar() + "'" : std::string("a non-scalar");
}
}  // namespace

void YamlReader::ReadScalar(const YAML::Node& node, const std::string& path, bool* value) const {
  if (!node.IsScalar() || !YAML::convert<bool>::decode(node, *value)) {
    throw MakeError(Where(node), "'", path, "': expected true or false, got ", Text(node));
  }
}

void YamlReader::ReadScalar(const YAML::Node& node, const std::string& path,
                            std::int64_t* value) const {
  const std::string text = node.IsScalar() ? node.Scalar() : std::string();
  char* end = nullptr;
  errno = 0;
  const long long parsed = text.empty() ? 0 : std::strtoll(text.c_str(), &end, 10);
  if (text.empty() || end == nullptr || *end != '\0' || errno == ERANGE) {
    throw MakeError(Where(node), "'", path, "': expected an integer, got ", Text(node));
  }
  *value = parsed;
}

void YamlReader::ReadScalar(const YAML::Node& node, const std::string& path, int* value) const {
  std::int64_t wide = 0;
  ReadScalar(node, path, &wide);
  if (wide < std::numeric_limits<int>::min() || wide > std::numeric_limits<int>::max()) {
    throw MakeError(Where(node), "'", path, "': integer ", wide, " is out of range");
  }
  *value = static_cast<int>(wide);
}

void YamlReader::ReadScalar(const YAML::Node& node, const std::string& path, double* value) const {
  const std::string text = node.IsScalar() ? node.Scalar() : std::string();
  // YAML spells infinities and NaN .inf, -.inf, .nan (any case); strtod does not know them.
  std::string lower;
  for (const char c : text) lower += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (lower == ".nan" || lower == ".inf" || lower == "+.inf" || lower == "-.inf") {
    throw MakeError(Where(node), "'", path, "': expected a finite number, got ", Text(node));
  }
  char* end = nullptr;
  const double parsed = text.empty() ? 0.0 : std::strtod(text.c_str(), &end);
  if (text.empty() || end == nullptr || *end != '\0') {
    throw MakeError(Where(node), "'", path, "': expected a number, got ", Text(node));
  }
  if (!std::isfinite(parsed)) {
    throw MakeError(Where(node), "'", path, "': expected a finite number, got ", Text(node));
  }
  *value = parsed;
}

void YamlReader::ReadScalar(const YAML::Node& node, const std::string& path,
                            std::string* value) const {
  if (!node.IsScalar()) throw MakeError(Where(node), "'", path, "': expected a string");
  *value = node.Scalar();
}

namespace {

// yaml-cpp tokenises a whole flow collection before its parser's depth guard (about 500 levels)
// runs: 10^7 '[' take 20 s and 2.5 GB before it reports "bad file". Flow brackets outside quoted
// scalars and comments are counted here first; a quote opens a scalar only where one can start.
constexpr int kMaxFlowDepth = 100;

void CheckFlowNesting(const std::string& text, const std::string& source) {
  int depth = 0;
  int line = 1;
  char quote = 0;  // the open quote, or 0
  char last = 0;   // the last non-blank character outside quotes on this line, or 0
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '\n') ++line;
    if (quote != 0) {
      if (c == '\\' && quote == '"') {
        ++i;  // an escape inside double quotes
      } else if (c == quote) {
        quote = 0;
        last = c;
      }
      continue;
    }
    if (c == '\n') {
      last = 0;
    } else if (c == '#' && (i == 0 || std::isspace(static_cast<unsigned char>(text[i - 1])))) {
      while (i + 1 < text.size() && text[i + 1] != '\n') ++i;  // a comment
    } else if ((c == '"' || c == '\'') && (last == 0 || std::strchr("[{,:-?", last) != nullptr)) {
      quote = c;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxFlowDepth) {
        throw MakeError(source, ":", line, ": malformed YAML: brackets nested more than ",
                        kMaxFlowDepth, " deep (a config needs a handful)");
      }
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
    if (!std::isspace(static_cast<unsigned char>(c)) && quote == 0) last = c;
  }
}

}  // namespace

YAML::Node ParseYaml(const std::string& text, const std::string& source) {
  CheckFlowNesting(text, source);
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& e) {
    // yaml-cpp's parser stops deep nesting (before the stack overflows) with a DeepRecursion
    // whose message is "bad file"; a Load() from text throws that message for nothing else.
    if (e.msg == YAML::ErrorMsg::BAD_FILE) {
      throw MakeError(source, ":", e.mark.line + 1,
                      ": malformed YAML: nested deeper than the parser allows (about 500 levels; "
                      "a config needs a handful)");
    }
    throw MakeError(source, ":", e.mark.line + 1, ": malformed YAML: ", e.msg);
  }
}

std::string FormatDouble(double value) {
  char buffer[32];
  for (int precision = 6; precision <= 17; ++precision) {
    std::snprintf(buffer, sizeof(buffer), "%.*g", precision, value);
    if (std::strtod(buffer, nullptr) == value) break;
  }
  std::string text(buffer);
  // Keep a decimal point so that the value reads back as a number, not as an integer.
  if (text.find_first_of(".en") == std::string::npos) text += ".0";
  return text;
}

void YamlWriter::WriteScalar(double value) { out_ << FormatDouble(value); }

}  // namespace codiff::config
