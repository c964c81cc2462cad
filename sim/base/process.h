#pragma once
// Running SUMO's command-line tools (netgenerate, netconvert, randomTrips.py, duarouter, sumo).

#include <sys/types.h>

#include <string>
#include <vector>

namespace codiff {

struct ProcessResult {
  int exit_code = -1;  ///< the program's exit status, or 128 + signal
  std::string output;  ///< stdout and stderr, interleaved
};

/// Runs argv[0] (looked up in PATH) with the given arguments and waits for it.
/// @throws codiff::Error if the program cannot be started at all.
ProcessResult RunProcess(const std::vector<std::string>& argv);

/// Runs and throws codiff::Error("<what> failed: <command> exited with N: <last output lines>")
/// unless it exits with 0.
void RunOrThrow(const std::vector<std::string>& argv, const std::string& what);

/// A program running in the background (output discarded) until Stop() or destruction.
class BackgroundProcess {
 public:
  /// @throws codiff::Error if the program cannot be started.
  explicit BackgroundProcess(const std::vector<std::string>& argv);
  ~BackgroundProcess();
  BackgroundProcess(const BackgroundProcess&) = delete;
  BackgroundProcess& operator=(const BackgroundProcess&) = delete;

  /// Terminates the program (SIGTERM, then SIGKILL after 2 s) and reaps it.
  void Stop();
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
};

/// A TCP port on 127.0.0.1 that was free a moment ago.
int FindFreeLoopbackPort();

/// The command line as one string, for messages.
std::string JoinCommand(const std::vector<std::string>& argv);

}  // namespace codiff
