#pragma once
// Files: atomic writes (nothing half-written is ever visible under the final name) and a
// content-addressed cache for generated SUMO files (networks, routes): a key is the hash of
// everything that determines the file, so a repeated run reuses it and a changed input misses.

#include <sys/types.h>

#include <cstdint>
#include <fstream>
#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace codiff {

/// 64-bit FNV-1a: stable across runs, platforms and compilers (std::hash is not).
std::uint64_t Fnv1a(const std::string& bytes, std::uint64_t seed = 0xcbf29ce484222325ULL);

/// Fnv1a(bytes) as 16 hex digits: what a file records of the bytes it was made from (a sweep's
/// job files of the scenario and weights their job read), to tell later whether they changed.
std::string Fnv1aHex(const std::string& bytes);

/// Hex digest of several strings, each length-prefixed so that ("ab","c") != ("a","bc").
std::string HashParts(const std::vector<std::string>& parts);

/// The whole content of a file. @throws codiff::Error if it cannot be read.
std::string ReadFileOrThrow(const std::string& path);

/// Writes `text` to `path` atomically (temporary file in the same folder, then rename), creating
/// the folder if it is missing. @throws codiff::Error saying why on failure; `path` is then
/// untouched.
void WriteFileAtomically(const std::string& path, const std::string& text);

/// Writes several files (path, content) so that an interrupt leaves all of them or none: each is
/// written under a temporary name first, then all are renamed with SIGINT, SIGTERM and SIGHUP held
/// back. @throws codiff::Error as WriteFileAtomically. A failure while writing replaces none of
/// the files; a rename that fails (rare once the data is on disk) leaves the ones before it.
void WriteFilesTogether(const std::vector<std::pair<std::string, std::string>>& files);

/// Checks, before long work, that `path` will be writable when the work is done: creates its
/// folder as WriteFileAtomically would, refuses a folder in its place, and writes and removes a
/// probe file beside it. @throws codiff::Error naming `path` and why (e.g. "Permission denied").
void CheckWritable(const std::string& path);

/// Marks a file as this process's temporary for as long as it lives: if SIGINT, SIGTERM or SIGHUP
/// ends the process meanwhile, the handler of RemoveTemporariesOnSignal() unlinks it. The file
/// itself is neither created nor removed here. At most 256 are registered at once (more are not
/// cleaned up on a signal, nothing else changes).
class RegisteredTemporary {
 public:
  explicit RegisteredTemporary(const std::string& path);
  ~RegisteredTemporary();
  RegisteredTemporary(const RegisteredTemporary&) = delete;
  RegisteredTemporary& operator=(const RegisteredTemporary&) = delete;

 private:
  int slot_ = -1;
};

/// Marks a running helper program (duarouter, netconvert, ...) for as long as it lives: on a
/// signal it is killed and reaped before the temporaries are unlinked, so that it cannot write
/// its output after they are gone. At most 16 at once.
class RegisteredChild {
 public:
  explicit RegisteredChild(pid_t pid);
  ~RegisteredChild();
  RegisteredChild(const RegisteredChild&) = delete;
  RegisteredChild& operator=(const RegisteredChild&) = delete;

 private:
  int slot_ = -1;
};

/// Installs, for SIGINT, SIGTERM and SIGHUP (unless ignored, e.g. under nohup), a handler that
/// kills every RegisteredChild, unlinks every RegisteredTemporary and re-raises the signal, so
/// that the process still ends by it (exit 130 for Ctrl-C). Call once, early in main(); calling
/// again does nothing.
void RemoveTemporariesOnSignal();

/// An output file written under a temporary name and renamed into place by Commit(); destroyed
/// without Commit() (an error, an interrupt), it removes the temporary file and leaves no output.
class AtomicOutput {
 public:
  /// @throws codiff::Error if the temporary file cannot be created.
  explicit AtomicOutput(std::string path);
  ~AtomicOutput();
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  std::ostream& stream() { return out_; }
  /// Flushes, checks and renames. @throws codiff::Error on any write failure.
  void Commit();

 private:
  std::string path_;
  std::string tmp_;
  RegisteredTemporary registered_;
  std::ofstream out_;
  bool committed_ = false;
};

/// The cache folder: $CODIFF_CACHE_DIR, else $XDG_CACHE_HOME/codiff, else ~/.cache/codiff.
std::string DefaultCacheDir();

/// Returns `dir/<name>`, making it with `make(tmp_path)` first if it does not exist. `make` writes
/// to a private temporary path that is renamed into place only when it returns, so concurrent
/// runs and interrupted runs never see a half-written file (the temporary is registered, and
/// removed on an error or a signal; `make` registers its own by-products).
std::string CachedFile(const std::string& dir, const std::string& name,
                       const std::function<void(const std::string& tmp_path)>& make,
                       bool* was_cached = nullptr);

}  // namespace codiff
