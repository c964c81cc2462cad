#include "sim/config_io.h"

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <limits>

namespace codiff::config {

YamlReader::YamlReader(const YAML::Node& node, std::string file, std::string path)
    : node_(node), file_(std::move(file)), path_(std::move(path)) {
  if (!node_.IsMap()) {
    throw MakeError(Where(node_), "'", path_.empty() ? "<top level>" : path_,
                    "': expected a mapping of keys to values");
  }
}

void YamlReader::Finish() const {
  const std::set<std::string> known(known_.begin(), known_.end());
  for (const auto& entry : node_) {
    const std::string key = entry.first.as<std::string>();
    if (known.count(key) == 0) {
      std::string allowed;
      for (const auto& name : known_) allowed += (allowed.empty() ? "" : ", ") + name;
      throw MakeError(Where(entry.first), "unknown key '", Join(key.c_str()), "' (allowed here: ",
                      allowed, ")");
    }
  }
}

std::string YamlReader::Where(const YAML::Node& node) const {
  const YAML::Mark mark = node.Mark();
  if (mark.line < 0) return file_ + ": ";
  return file_ + ":" + std::to_string(mark.line + 1) + ": ";
}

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

YAML::Node ParseYaml(const std::string& text, const std::string& source) {
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& e) {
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
