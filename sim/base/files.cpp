#include "sim/base/files.h"

#include <pthread.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>

#include "sim/base/error.h"

namespace codiff {
namespace fs = std::filesystem;

std::uint64_t Fnv1a(const std::string& bytes, std::uint64_t seed) {
  std::uint64_t hash = seed;
  for (const unsigned char c : bytes) {
    hash ^= c;
    hash *= 0x100000001b3ULL;
  }
  return hash;
}

namespace {

std::string Hex(std::uint64_t hash) {
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(hash));
  return hex;
}

}  // namespace

std::string Fnv1aHex(const std::string& bytes) { return Hex(Fnv1a(bytes)); }

std::string HashParts(const std::vector<std::string>& parts) {
  std::uint64_t hash = 0xcbf29ce484222325ULL;
  for (const auto& part : parts) {
    hash = Fnv1a(std::to_string(part.size()) + ":" + part, hash);
  }
  return Hex(hash);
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

// The registry the signal handler reads: fixed storage and lock-free atomics only, since a
// handler may neither allocate nor lock. A slot is claimed (kFree -> kWriting), filled, then
// published (kReady); the handler unlinks only published paths.
constexpr int kSlots = 256;
constexpr std::size_t kMaxPath = 4096;
enum SlotState : int { kFree, kWriting, kReady };
struct Slot {
  std::atomic<int> state{kFree};
  char path[kMaxPath] = {};
};
Slot g_slots[kSlots];
static_assert(std::atomic<int>::is_always_lock_free, "the signal handler needs lock-free atomics");

constexpr int kChildSlots = 16;
std::atomic<pid_t> g_children[kChildSlots];  // 0 = free
static_assert(std::atomic<pid_t>::is_always_lock_free,
              "the signal handler needs lock-free atomics");

void RemoveTemporariesAndReraise(int signal_number) {
  for (std::atomic<pid_t>& child : g_children) {
    const pid_t pid = child.load();
    if (pid <= 0) continue;
    kill(pid, SIGKILL);
    waitpid(pid, nullptr, 0);
  }
  for (Slot& slot : g_slots) {
    if (slot.state.load() == kReady) unlink(slot.path);
  }
  // SA_RESETHAND restored the default action; the signal is blocked until this returns, and
  // then ends the process as it would have without the handler.
  raise(signal_number);
}
}  // namespace

RegisteredTemporary::RegisteredTemporary(const std::string& path) {
  std::error_code error;
  const std::string absolute = fs::absolute(path, error).string();
  if (error || absolute.size() >= kMaxPath) return;
  for (int i = 0; i < kSlots; ++i) {
    int expected = kFree;
    if (!g_slots[i].state.compare_exchange_strong(expected, kWriting)) continue;
    std::memcpy(g_slots[i].path, absolute.c_str(), absolute.size() + 1);
    g_slots[i].state.store(kReady);
    slot_ = i;
    return;
  }
}

RegisteredTemporary::~RegisteredTemporary() {
  if (slot_ >= 0) g_slots[slot_].state.store(kFree);
}

RegisteredChild::RegisteredChild(pid_t pid) {
  for (int i = 0; i < kChildSlots; ++i) {
    pid_t expected = 0;
    if (g_children[i].compare_exchange_strong(expected, pid)) {
      slot_ = i;
      return;
    }
  }
}

RegisteredChild::~RegisteredChild() {
  if (slot_ >= 0) g_children[slot_].store(0);
}

void RemoveTemporariesOnSignal() {
  static bool installed = false;
  if (installed) return;
  installed = true;
  for (const int signal_number : {SIGINT, SIGTERM, SIGHUP}) {
    struct sigaction current {};
    if (sigaction(signal_number, nullptr, &current) != 0 || current.sa_handler == SIG_IGN) continue;
    struct sigaction action {};
    action.sa_handler = RemoveTemporariesAndReraise;
    sigemptyset(&action.sa_mask);  // the other two wait until the handler is done
    for (const int other : {SIGINT, SIGTERM, SIGHUP}) sigaddset(&action.sa_mask, other);
    action.sa_flags = SA_RESETHAND;
    sigaction(signal_number, &action, nullptr);
  }
}

namespace {

// Creates the folder `path` goes in. @throws codiff::Error naming `path` and why.
void CreateParent(const std::string& path) {
  const fs::path parent = fs::path(path).parent_path();
  std::error_code error;
  if (parent.empty() || fs::is_directory(parent, error)) return;
  fs::create_directories(parent, error);
  if (error) {
    throw MakeError(path, ": cannot create its folder ", parent.string(), ": ", error.message());
  }
}

// Writes `text` to `tmp`. @throws codiff::Error naming `path` and errno's reason.
void WriteOrThrow(const std::string& tmp, const std::string& path, const std::string& text) {
  errno = 0;
  std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
  out << text;
  out.flush();
  if (!out) {
    const std::string why = errno != 0 ? std::strerror(errno) : "write failed";
    out.close();
    std::remove(tmp.c_str());
    throw MakeError(path, ": cannot write: ", why);
  }
}

}  // namespace

void CheckWritable(const std::string& path) {
  std::error_code error;
  if (fs::is_directory(path, error)) throw MakeError(path, ": is a folder, expected a file name");
  CreateParent(path);
  const std::string probe = TempSibling(path);
  const RegisteredTemporary registered(probe);
  WriteOrThrow(probe, path, "");
  std::remove(probe.c_str());
}

void WriteFileAtomically(const std::string& path, const std::string& text) {
  CreateParent(path);
  const std::string tmp = TempSibling(path);
  const RegisteredTemporary registered(tmp);
  WriteOrThrow(tmp, path, text);
  std::error_code error;
  fs::rename(tmp, path, error);
  if (error) {
    std::remove(tmp.c_str());
    throw MakeError(path, ": cannot move into place: ", error.message());
  }
}

void WriteFilesTogether(const std::vector<std::pair<std::string, std::string>>& files) {
  std::vector<std::string> temporaries;
  std::vector<std::unique_ptr<RegisteredTemporary>> registered;
  auto remove_all = [&] {
    for (const std::string& tmp : temporaries) std::remove(tmp.c_str());
  };
  try {
    for (const auto& [path, text] : files) {
      CreateParent(path);
      temporaries.push_back(TempSibling(path));
      registered.push_back(std::make_unique<RegisteredTemporary>(temporaries.back()));
      WriteOrThrow(temporaries.back(), path, text);
    }
  } catch (...) {
    remove_all();
    throw;
  }
  // Held-back signals are delivered when the mask is restored, after the last rename: the
  // handler then finds no temporaries and the files are complete.
  sigset_t interrupts, saved;
  sigemptyset(&interrupts);
  for (const int signal_number : {SIGINT, SIGTERM, SIGHUP}) sigaddset(&interrupts, signal_number);
  pthread_sigmask(SIG_BLOCK, &interrupts, &saved);
  std::string failure;
  for (std::size_t i = 0; i < files.size() && failure.empty(); ++i) {
    std::error_code error;
    fs::rename(temporaries[i], files[i].first, error);
    if (error) failure = files[i].first + ": cannot move into place: " + error.message();
  }
  if (!failure.empty()) remove_all();
  pthread_sigmask(SIG_SETMASK, &saved, nullptr);
  if (!failure.empty()) throw MakeError(failure);
}

AtomicOutput::AtomicOutput(std::string path)
    : path_(std::move(path)), tmp_(TempSibling(path_)), registered_(tmp_) {
  CreateParent(path_);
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
  std::string path = dir + "/" + name;
  if (fs::is_regular_file(path)) {
    if (was_cached != nullptr) *was_cached = true;
    return path;
  }
  // Keep the real extension at the end: SUMO's tools choose formats by it.
  const std::string tmp = dir + "/tmp" + std::to_string(getpid()) + "-" + name;
  const RegisteredTemporary registered(tmp);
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

}  // namespace codiff
