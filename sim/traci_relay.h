#pragma once
// A loopback relay between libtraci and a TraCI server that checks what the server sends.
//
// libtraci trusts its server: a message length it cannot use trips an assertion in SUMO's socket
// code (the process aborts), an absurd one makes it allocate gigabytes, and a server that accepts
// and never answers blocks it forever. libtraci connects to the relay instead; the relay forwards
// every byte both ways, reads the length prefix of each message the server sends (a TraCI message
// is a 4-byte big-endian length, the prefix included, then its commands), and cuts the
// connection — saying why in Failure() — when a length is impossible or a request goes
// unanswered for too long. libtraci then fails with an ordinary exception.

#include <cstdint>
#include <mutex>
#include <string>
#include <thread>

namespace codiff::sim {

class TraciRelay {
 public:
  /// Largest server message the relay lets through. Our sessions' biggest answers (a lane's
  /// shape, a subscription of every vehicle) are kilobytes.
  static constexpr std::int64_t kMaxMessageBytes = 64 << 20;

  /// Connects to host:port (trying `retries` + 1 times, 1 s apart), then listens on a free
  /// loopback port for libtraci. A request the server leaves unanswered for `answer_timeout_s`
  /// cuts the connection.
  /// @throws codiff::Error "<reason>" (e.g. "Connection refused") if the server cannot be reached.
  TraciRelay(const std::string& host, int port, int retries, double answer_timeout_s);
  ~TraciRelay();
  TraciRelay(const TraciRelay&) = delete;
  TraciRelay& operator=(const TraciRelay&) = delete;

  /// The loopback port libtraci should connect to.
  int port() const { return listen_port_; }

  /// Why the relay cut the connection ("no answer within 2 s", "the server sent a message of -1
  /// bytes ..."), or "" if it did not.
  std::string Failure() const;
  /// Whether the connection was cut because an answer did not come in time.
  bool TimedOut() const;

 private:
  void Run();
  void Relay(int client);
  bool ForwardToClient(int client, const char* data, std::int64_t size);
  void Fail(const std::string& why, bool timed_out = false);

  double answer_timeout_s_;
  int server_ = -1;  // the TraCI server
  int listener_ = -1;
  int listen_port_ = 0;
  int wake_[2] = {-1, -1};  // a pipe: the destructor's write ends Run()
  std::thread thread_;
  mutable std::mutex mutex_;
  std::string failure_;
  bool timed_out_ = false;

  // The server's message being read: its 4-byte length prefix, then `body_left_` bytes.
  unsigned char prefix_[4] = {0, 0, 0, 0};
  int prefix_read_ = 0;
  std::int64_t body_left_ = 0;
};

}  // namespace codiff::sim
