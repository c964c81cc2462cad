#include "sim/base/process.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>

#include "sim/base/error.h"
#include "sim/base/files.h"

namespace codiff {

namespace {

std::vector<char*> Argv(const std::vector<std::string>& argv) {
  std::vector<char*> out;
  out.reserve(argv.size() + 1);
  for (const auto& arg : argv) out.push_back(const_cast<char*>(arg.c_str()));
  out.push_back(nullptr);
  return out;
}

// Spawns argv with stdout and stderr sent to `output_fd` (or /dev/null when -1).
pid_t Spawn(const std::vector<std::string>& argv, int output_fd) {
  if (argv.empty()) throw Error("cannot run an empty command");
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (output_fd >= 0) {
    posix_spawn_file_actions_adddup2(&actions, output_fd, STDOUT_FILENO);
    posix_spawn_file_actions_adddup2(&actions, output_fd, STDERR_FILENO);
  } else {
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  }
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  pid_t pid = -1;
  std::vector<char*> args = Argv(argv);
  const int rc = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    throw MakeError("cannot start '", argv[0], "': ", std::strerror(rc),
                    " (is SUMO installed? run tools/setup.sh)");
  }
  return pid;
}

int Wait(pid_t pid) {
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return -1;
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

std::string LastLines(const std::string& text, int count) {
  std::size_t pos = text.size();
  while (pos > 0 && (text[pos - 1] == '\n' || text[pos - 1] == ' ')) --pos;
  const std::size_t end = pos;
  for (int seen = 0; pos > 0; --pos) {
    if (text[pos - 1] == '\n' && ++seen == count) break;
  }
  std::string tail = text.substr(pos, end - pos);
  for (char& c : tail) {
    if (c == '\n') c = ' ';
  }
  return tail;
}

}  // namespace

std::string JoinCommand(const std::vector<std::string>& argv) {
  std::string out;
  for (const auto& arg : argv) out += (out.empty() ? "" : " ") + arg;
  return out;
}

ProcessResult RunProcess(const std::vector<std::string>& argv) {
  char path[] = "/tmp/codiff-proc-XXXXXX";
  const int fd = mkstemp(path);
  if (fd < 0) throw MakeError("cannot create a temporary file: ", std::strerror(errno));
  const RegisteredTemporary registered_output(path);
  ProcessResult result;
  try {
    const pid_t pid = Spawn(argv, fd);
    const RegisteredChild registered_child(pid);
    result.exit_code = Wait(pid);
  } catch (...) {
    close(fd);
    unlink(path);
    throw;
  }
  close(fd);
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  result.output = text.str();
  unlink(path);
  return result;
}

void RunOrThrow(const std::vector<std::string>& argv, const std::string& what) {
  const ProcessResult result = RunProcess(argv);
  if (result.exit_code != 0) {
    throw MakeError(what, " failed: '", JoinCommand(argv), "' exited with ", result.exit_code, ": ",
                    LastLines(result.output, 3));
  }
}

BackgroundProcess::BackgroundProcess(const std::vector<std::string>& argv)
    : pid_(Spawn(argv, -1)) {}

BackgroundProcess::~BackgroundProcess() { Stop(); }

void BackgroundProcess::Stop() {
  if (pid_ <= 0) return;
  kill(pid_, SIGTERM);
  for (int i = 0; i < 200; ++i) {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  kill(pid_, SIGKILL);
  Wait(pid_);
  pid_ = -1;
}

int FindFreeLoopbackPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw MakeError("cannot open a socket: ", std::strerror(errno));
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  socklen_t length = sizeof(address);
  if (bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) != 0) {
    close(fd);
    throw MakeError("cannot find a free loopback port: ", std::strerror(errno));
  }
  const int port = ntohs(address.sin_port);
  close(fd);
  return port;
}

}  // namespace codiff
