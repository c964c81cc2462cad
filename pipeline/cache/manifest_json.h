#pragma once
// The JSON every level of the training cache keeps its manifest in: the key as [field, value]
// pairs and the format it was written in, read with errors that name the file and the field.
// Internal to the cache's levels (frame_cache.cpp, pipeline/tcm/latent_level.cpp).

#include <nlohmann/json.hpp>
#include <string>

#include "pipeline/cache/frame_cache.h"
#include "sim/base/error.h"
#include "sim/base/files.h"

namespace codiff::pipeline {

class ManifestJson {
 public:
  using Json = nlohmann::ordered_json;

  /// Parses `path` (the manifest of the level in `dir`) and checks its "format" is `format`.
  /// @throws codiff::Error naming the file, or the folder and both formats (with how to rebuild).
  ManifestJson(const std::string& dir, const std::string& path, const char* format,
               const char* what)
      : path_(path), what_(what) {
    try {
      json_ = Json::parse(ReadFileOrThrow(path));
    } catch (const Json::exception& e) {
      throw MakeError(path, ": not a ", what, " manifest (", e.what(), ")");
    }
    if (Need("format") != format) {
      throw MakeError(dir, ": ", what, " format ", Need("format").dump(), "; this codiff reads ",
                      format, ": remove ", dir, " and build it again");
    }
  }

  /// @throws codiff::Error naming the file and the field when it is missing.
  const Json& Need(const char* field) const {
    if (!json_.contains(field)) throw MakeError(path_, ": field '", field, "' is missing");
    return json_[field];
  }

  /// The "key" field. @throws codiff::Error naming the file unless it is [field, value] pairs.
  CacheKey Key() const {
    const Json& j = Need("key");
    CacheKey key;
    if (!j.is_array()) throw MakeError(path_, ": field 'key': expected a list of [field, value]");
    for (const Json& pair : j) {
      if (!pair.is_array() || pair.size() != 2 || !pair[0].is_string() || !pair[1].is_string()) {
        throw MakeError(path_, ": field 'key': expected [field, value] pairs of strings");
      }
      key.emplace_back(pair[0].get<std::string>(), pair[1].get<std::string>());
    }
    return key;
  }

  /// Reads a field with `read`, a JSON type error becoming one naming the file.
  template <class Read>
  auto Get(Read&& read) const {
    try {
      return read(*this);
    } catch (const Json::exception& e) {
      throw MakeError(path_, ": not a ", what_, " manifest (", e.what(), ")");
    }
  }

  static Json KeyJson(const CacheKey& key) {
    Json j = Json::array();
    for (const auto& [field, value] : key) j.push_back({field, value});
    return j;
  }

 private:
  std::string path_;
  const char* what_;
  Json json_;
};

}  // namespace codiff::pipeline
