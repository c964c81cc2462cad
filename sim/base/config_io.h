#pragma once
// Strict YAML <-> typed config structs.
//
// A config struct lists its fields once, in a Serialize() member that both directions share:
//
//   struct GridNetwork {
//     int x_number = 4;                      // the default lives here and nowhere else
//     template <class Archive>
//     void Serialize(Archive* a) { a->Visit("x_number", &x_number); }
//   };
//
// YamlReader fills a struct from a YAML mapping: a missing optional key keeps the default, a
// missing required key, an unknown or repeated key, a wrong type or a non-finite number is a
// codiff::Error naming the file, the line and the dotted field path. YamlWriter emits the effective
// config, which reads back to the same struct.

#include <yaml-cpp/yaml.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "sim/base/error.h"

namespace codiff::config {

enum class Presence { kOptional, kRequired };

template <typename T, typename = void>
struct IsStruct : std::false_type {};
template <typename T>
struct IsStruct<T, std::void_t<decltype(&T::template Serialize<int>)>> : std::true_type {};

template <typename T>
struct IsOptional : std::false_type {};
template <typename T>
struct IsOptional<std::optional<T>> : std::true_type {};

/// An enum class that configs and flags name in words. Specialise it beside the enum:
///
///   enum class Sampler { kDdim, kDdpm };
///   template <>
///   struct config::EnumTable<Sampler> {
///     static constexpr std::array<std::pair<Sampler, const char*>, 2> kNames{
///         {{Sampler::kDdim, "ddim"}, {Sampler::kDdpm, "ddpm"}}};
///   };
///
/// YAML reads and writes it by name ("expected ddim | ddpm, got 'x'"); tools/flags.h gives CLI11
/// the same table. Code past the edge compares enums, never the words.
template <typename E>
struct EnumTable;
template <typename T, typename = void>
struct IsNamedEnum : std::false_type {};
template <typename T>
struct IsNamedEnum<T, std::void_t<decltype(EnumTable<T>::kNames)>> : std::true_type {};

/// The word for `value` (every value of a named enum has one).
template <typename E>
const char* NameOf(E value) {
  for (const auto& [e, name] : EnumTable<E>::kNames) {
    if (e == value) return name;
  }
  return "?";
}

/// "ddim | ddpm": the words `E` accepts, in its table's order.
template <typename E>
std::string EnumChoices() {
  std::string list;
  for (const auto& [e, name] : EnumTable<E>::kNames)
    list += (list.empty() ? "" : " | ") + std::string(name);
  return list;
}

/// The value named `name`, or nullopt.
template <typename E>
std::optional<E> EnumFromName(const std::string& name) {
  for (const auto& [e, word] : EnumTable<E>::kNames) {
    if (name == word) return e;
  }
  return std::nullopt;
}

/// The value named `name`. @throws codiff::Error "<what>: expected a | b, got 'x'".
template <typename E>
E ParseEnum(const std::string& name, const std::string& what) {
  if (const std::optional<E> e = EnumFromName<E>(name)) return *e;
  throw MakeError(what, ": expected ", EnumChoices<E>(), ", got '", name, "'");
}

template <typename T>
struct IsVector : std::false_type {};
template <typename T>
struct IsVector<std::vector<T>> : std::true_type {};

template <typename T>
struct IsStringMap : std::false_type {};
template <typename T>
struct IsStringMap<std::map<std::string, T>> : std::true_type {};

/// Reads one YAML mapping into a struct; call Finish() after the struct's Serialize().
class YamlReader {
 public:
  /// `file` names the source in messages; `path` is the dotted prefix of this mapping ("" at top).
  /// An `overlay` reads a partial struct onto a filled one: required keys may be left out (they
  /// keep what the struct holds), as may every key of a nested mapping.
  YamlReader(const YAML::Node& node, std::string file, std::string path, bool overlay = false);

  template <typename T>
  void Visit(const char* key, T* value, Presence presence = Presence::kOptional) {
    known_.emplace_back(key);
    const YAML::Node child = node_[key];
    if (!child) {
      if (presence == Presence::kRequired && !overlay_) {
        throw MakeError(Where(node_), "missing required key '", Join(key), "'");
      }
      return;
    }
    Read(child, Join(key), value);
  }

  /// Throws on any key of the mapping that no Visit() asked for.
  void Finish() const;

  /// Reads a whole struct from `node`, strictly.
  template <typename T>
  static void ReadStruct(const YAML::Node& node, const std::string& file, const std::string& path,
                         T* value) {
    YamlReader reader(node, file, path);
    value->Serialize(&reader);
    reader.Finish();
  }

  /// Reads a partial struct from `node` onto `value`, strictly (unknown keys are errors): the
  /// keys it names replace the struct's values, nested mappings are read onto the nested
  /// structs, lists are replaced whole, and every key it leaves out keeps its value.
  template <typename T>
  static void OverlayStruct(const YAML::Node& node, const std::string& file,
                            const std::string& path, T* value) {
    YamlReader reader(node, file, path, /*overlay=*/true);
    value->Serialize(&reader);
    reader.Finish();
  }

 private:
  template <typename T>
  void Read(const YAML::Node& node, const std::string& path, T* value) const {
    if constexpr (IsStruct<T>::value) {
      if (!node.IsMap()) throw MakeError(Where(node), "'", path, "': expected a mapping");
      if (overlay_) {
        OverlayStruct(node, file_, path, value);
      } else {
        ReadStruct(node, file_, path, value);
      }
    } else if constexpr (IsOptional<T>::value) {
      // null (~) unsets it: "the default" (the scenario's, the weights').
      if (node.IsNull()) {
        value->reset();
        return;
      }
      typename T::value_type item = value->value_or(typename T::value_type{});
      Read(node, path, &item);
      *value = std::move(item);
    } else if constexpr (IsNamedEnum<T>::value) {
      std::string word;
      ReadScalar(node, path, &word);
      const std::optional<T> e = EnumFromName<T>(word);
      if (!e) {
        throw MakeError(Where(node), "'", path, "': expected ", EnumChoices<T>(), ", got '", word,
                        "'");
      }
      *value = *e;
    } else if constexpr (IsVector<T>::value) {
      if (!node.IsSequence()) throw MakeError(Where(node), "'", path, "': expected a list");
      value->clear();
      for (std::size_t i = 0; i < node.size(); ++i) {
        typename T::value_type item{};
        Read(node[i], path + "[" + std::to_string(i) + "]", &item);
        value->push_back(std::move(item));
      }
    } else if constexpr (IsStringMap<T>::value) {
      // A mapping read onto a filled one replaces the keys it names and keeps the others (a
      // sweep variant's fusion_weights over the sweep's).
      if (!node.IsMap()) throw MakeError(Where(node), "'", path, "': expected a mapping");
      CheckKeys(node, path);
      for (const auto& entry : node) {
        const std::string key = KeyOf(entry.first, path);
        typename T::mapped_type item{};
        Read(entry.second, path + "." + key, &item);
        (*value)[key] = std::move(item);
      }
    } else {
      ReadScalar(node, path, value);
    }
  }

  void ReadScalar(const YAML::Node& node, const std::string& path, bool* value) const;
  void ReadScalar(const YAML::Node& node, const std::string& path, int* value) const;
  void ReadScalar(const YAML::Node& node, const std::string& path, std::int64_t* value) const;
  void ReadScalar(const YAML::Node& node, const std::string& path, double* value) const;
  void ReadScalar(const YAML::Node& node, const std::string& path, std::string* value) const;

  /// A key of the mapping at `path` as text. @throws codiff::Error if it is a list or a mapping.
  std::string KeyOf(const YAML::Node& key, const std::string& path) const;
  /// Throws on a repeated key of `map`, or one that is a list or mapping (`path` names `map`).
  void CheckKeys(const YAML::Node& map, const std::string& path) const;
  std::string Where(const YAML::Node& node) const;
  std::string Join(const char* key) const { return path_.empty() ? key : path_ + "." + key; }

  YAML::Node node_;
  std::string file_;
  std::string path_;
  bool overlay_ = false;
  std::vector<std::string> known_;
};

/// Throws "<file>:<line>: duplicate key '<path>.<key>' (first on line N)" for a key `map` holds
/// twice (yaml-cpp keeps both and node[key] finds the first, so the second would be ignored
/// without a word), and "keys must be names" for a list or mapping used as a key. `path` names
/// `map` in messages ("" at the top level).
void RejectRepeatedKeys(const YAML::Node& map, const std::string& file, const std::string& path);

/// Parses YAML text; a syntax error, or nesting deeper than yaml-cpp's guard allows, becomes a
/// codiff::Error "<source>:<line>: malformed YAML: ...".
YAML::Node ParseYaml(const std::string& text, const std::string& source);

/// Reads a whole config struct strictly from YAML text (empty text keeps every default).
template <typename T>
T ReadConfigText(const std::string& text, const std::string& source) {
  T value;
  const YAML::Node root = ParseYaml(text, source);
  if (root && !root.IsNull()) YamlReader::ReadStruct(root, source, "", &value);
  return value;
}

/// Reads the settings of YAML text onto a filled struct (YamlReader::OverlayStruct): what the text
/// names changes, the rest stays. Empty text changes nothing.
template <typename T>
void OverlayConfigText(const std::string& text, const std::string& source, T* value) {
  const YAML::Node root = ParseYaml(text, source);
  if (root && !root.IsNull()) YamlReader::OverlayStruct(root, source, "", value);
}

/// Emits a struct as YAML (block style, numbers printed so that they read back exactly).
class YamlWriter {
 public:
  YamlWriter() = default;

  template <typename T>
  void Visit(const char* key, T* value, Presence = Presence::kOptional) {
    out_ << YAML::Key << key << YAML::Value;
    Write(*value);
  }

  template <typename T>
  static std::string WriteStruct(const T& value) {
    YamlWriter writer;
    writer.Write(value);
    return std::string(writer.out_.c_str()) + "\n";
  }

 private:
  template <typename T>
  void Write(const T& value) {
    if constexpr (IsStruct<T>::value) {
      T copy = value;
      out_ << YAML::BeginMap;
      copy.Serialize(this);
      out_ << YAML::EndMap;
    } else if constexpr (IsOptional<T>::value) {
      if (value) {
        Write(*value);
      } else {
        out_ << YAML::Null;
      }
    } else if constexpr (IsNamedEnum<T>::value) {
      out_ << NameOf(value);
    } else if constexpr (IsVector<T>::value) {
      out_ << YAML::Flow << YAML::BeginSeq;
      for (const auto& item : value) Write(item);
      out_ << YAML::EndSeq;
    } else if constexpr (IsStringMap<T>::value) {
      out_ << YAML::BeginMap;
      for (const auto& [key, item] : value) {
        out_ << YAML::Key << key << YAML::Value;
        Write(item);
      }
      out_ << YAML::EndMap;
    } else {
      WriteScalar(value);
    }
  }

  void WriteScalar(bool value) { out_ << (value ? "true" : "false"); }
  void WriteScalar(int value) { out_ << value; }
  void WriteScalar(std::int64_t value) { out_ << value; }
  void WriteScalar(double value);
  void WriteScalar(const std::string& value) { out_ << YAML::DoubleQuoted << value; }

  YAML::Emitter out_;
};

/// Formats a finite double with the fewest digits that read back to the same value.
std::string FormatDouble(double value);

}  // namespace codiff::config
