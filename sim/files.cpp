#include "sim/files.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "sim/error.h"

namespace codiff::sim {
namespace fs = std::filesystem;

std::uint64_t Fnv1a(const std::string& bytes, std::uint64_t seed) {
  std::uint64_t hash = seed;
  for (const unsigned char c : bytes) {
    hash ^= c;
    hash *= 0x100000001b3ULL;
  }
  return hash;
}

std::string HashParts(const std::vector<std::string>& parts) {
  std::uint64_t hash = 0xcbf29ce484222325ULL;
  for (const auto& part : parts) {
    hash = Fnv1a(std::to_string(part.size()) + ":" + part, hash);
  }
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(hash));
  return hex;
}

std::string ReadFileOrThrow(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw MakeError(path, ": cannot open for reading");
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

namespace {
std::string TempSibling(const std::string& path) {
  return path + ".tmp." + std::to_string(getpid());
}
}  // namespace

void WriteFileAtomically(const std::string& path, const std::string& text) {
  const std::string tmp = TempSibling(path);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) {
      std::remove(tmp.c_str());
      throw MakeError(path, ": cannot write");
    }
  }
  std::error_code error;
  fs::rename(tmp, path, error);
  if (error) {
    std::remove(tmp.c_str());
    throw MakeError(path, ": cannot move into place: ", error.message());
  }
}

AtomicOutput::AtomicOutput(std::string path)
    : path_(std::move(path)), tmp_(TempSibling(path_)) {
  const fs::path parent = fs::path(path_).parent_path();
  std::error_code error;
  if (!parent.empty()) fs::create_directories(parent, error);
  out_.open(tmp_, std::ios::binary | std::ios::trunc);
  if (!out_) throw MakeError(path_, ": cannot open for writing");
}

AtomicOutput::~AtomicOutput() {
  if (committed_) return;
  out_.close();
  std::remove(tmp_.c_str());
}

void AtomicOutput::Commit() {
  out_.flush();
  const bool ok = static_cast<bool>(out_);
  out_.close();
  if (!ok) throw MakeError(path_, ": write failed (disk full?)");
  std::error_code error;
  fs::rename(tmp_, path_, error);
  if (error) throw MakeError(path_, ": cannot move into place: ", error.message());
  committed_ = true;
}

std::string DefaultCacheDir() {
  if (const char* dir = std::getenv("CODIFF_CACHE_DIR"); dir != nullptr && *dir != '\0') return dir;
  if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg != nullptr && *xdg != '\0') {
    return std::string(xdg) + "/codiff";
  }
  if (const char* home = std::getenv("HOME"); home != nullptr && *home != '\0') {
    return std::string(home) + "/.cache/codiff";
  }
  return "/tmp/codiff-cache";
}

std::string CachedFile(const std::string& dir, const std::string& name,
                       const std::function<void(const std::string& tmp_path)>& make,
                       bool* was_cached) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error) throw MakeError(dir, ": cannot create cache folder: ", error.message());
  const std::string path = dir + "/" + name;
  if (fs::is_regular_file(path)) {
    if (was_cached != nullptr) *was_cached = true;
    return path;
  }
  // Keep the real extension at the end: SUMO's tools choose formats by it.
  const std::string tmp = dir + "/tmp" + std::to_string(getpid()) + "-" + name;
  try {
    make(tmp);
  } catch (...) {
    fs::remove(tmp, error);
    throw;
  }
  if (!fs::is_regular_file(tmp)) throw MakeError(tmp, ": generator produced no file");
  fs::rename(tmp, path, error);
  if (error) throw MakeError(path, ": cannot move into the cache: ", error.message());
  if (was_cached != nullptr) *was_cached = false;
  return path;
}

}  // namespace codiff::sim
