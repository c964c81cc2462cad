#include "sim/traci_relay.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <sstream>

#include "sim/base/error.h"

namespace codiff::sim {

namespace {

using Clock = std::chrono::steady_clock;

// TraCI is request-answer in small messages: without TCP_NODELAY each hop would wait for
// Nagle's timer (tens of ms per step). libtraci sets it on its own socket.
void NoDelay(int fd) {
  const int one = 1;
  ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
}

// One connection attempt to every address of host:port; the socket, or -1 with `reason` set.
int TryConnect(const std::string& host, int port, std::string* reason) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  const int status = ::getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &found);
  if (status != 0) {
    *reason = ::gai_strerror(status);
    return -1;
  }
  int fd = -1;
  for (const addrinfo* a = found; a != nullptr && fd < 0; a = a->ai_next) {
    fd = ::socket(a->ai_family, a->ai_socktype, a->ai_protocol);
    if (fd < 0) continue;
    if (::connect(fd, a->ai_addr, a->ai_addrlen) != 0) {
      *reason = std::strerror(errno);
      ::close(fd);
      fd = -1;
    }
  }
  ::freeaddrinfo(found);
  return fd;
}

// A listening socket on a free loopback port; returns it and sets *port.
int ListenOnLoopback(int* port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw MakeError("cannot open a socket: ", std::strerror(errno));
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(address);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&address), length) != 0 || ::listen(fd, 1) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) != 0) {
    const std::string reason = std::strerror(errno);
    ::close(fd);
    throw MakeError("cannot listen on a loopback port: ", reason);
  }
  *port = ntohs(address.sin_port);
  return fd;
}

bool SendAll(int fd, const char* data, std::int64_t size) {
  while (size > 0) {
    const ssize_t sent = ::send(fd, data, static_cast<std::size_t>(size), MSG_NOSIGNAL);
    if (sent < 0 && errno == EINTR) continue;
    if (sent <= 0) return false;
    data += sent;
    size -= sent;
  }
  return true;
}

}  // namespace

TraciRelay::TraciRelay(const std::string& host, int port, int retries, double answer_timeout_s)
    : answer_timeout_s_(answer_timeout_s) {
  std::string reason;
  for (int attempt = 0; attempt <= retries && server_ < 0; ++attempt) {
    if (attempt > 0) std::this_thread::sleep_for(std::chrono::seconds(1));
    server_ = TryConnect(host, port, &reason);
  }
  if (server_ < 0) throw MakeError(reason);
  NoDelay(server_);
  try {
    listener_ = ListenOnLoopback(&listen_port_);
  } catch (...) {
    ::close(server_);
    throw;
  }
  if (::pipe(wake_) != 0) {
    ::close(server_);
    ::close(listener_);
    throw MakeError("cannot create a pipe: ", std::strerror(errno));
  }
  thread_ = std::thread([this] { Run(); });
}

TraciRelay::~TraciRelay() {
  const char stop = 0;
  while (::write(wake_[1], &stop, 1) < 0 && errno == EINTR) {
  }
  thread_.join();
  for (int fd : {server_, listener_, wake_[0], wake_[1]}) ::close(fd);
}

std::string TraciRelay::Failure() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return failure_;
}

bool TraciRelay::TimedOut() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return timed_out_;
}

void TraciRelay::Fail(const std::string& why, bool timed_out) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!failure_.empty()) return;
  failure_ = why;
  timed_out_ = timed_out;
}

void TraciRelay::Run() {
  pollfd fds[2] = {{listener_, POLLIN, 0}, {wake_[0], POLLIN, 0}};
  while (::poll(fds, 2, -1) < 0) {
    if (errno != EINTR) return;
  }
  if (fds[1].revents != 0) return;
  const int client = ::accept(listener_, nullptr, nullptr);
  if (client < 0) return;
  NoDelay(client);
  Relay(client);
  // Closing libtraci's end makes its pending or next receive fail ("peer shutdown").
  ::close(client);
}

void TraciRelay::Relay(int client) {
  char buffer[1 << 16];
  bool awaiting = false;  // a request is out, or an answer is incomplete
  Clock::time_point last_heard = Clock::now();
  for (;;) {
    int wait_ms = -1;
    if (awaiting) {
      const double waited = std::chrono::duration<double>(Clock::now() - last_heard).count();
      wait_ms = static_cast<int>(std::max(0.0, answer_timeout_s_ - waited) * 1000.0) + 1;
    }
    pollfd fds[3] = {{client, POLLIN, 0}, {server_, POLLIN, 0}, {wake_[0], POLLIN, 0}};
    const int ready = ::poll(fds, 3, wait_ms);
    if (ready < 0 && errno == EINTR) continue;
    if (ready < 0 || fds[2].revents != 0) return;
    if (ready == 0) {
      const double waited = std::chrono::duration<double>(Clock::now() - last_heard).count();
      if (waited < answer_timeout_s_) continue;
      std::ostringstream why;
      why << "no answer within " << answer_timeout_s_ << " s";
      return Fail(why.str(), true);
    }
    if (fds[0].revents != 0) {
      const ssize_t got = ::recv(client, buffer, sizeof(buffer), 0);
      if (got <= 0 || !SendAll(server_, buffer, got)) return;  // libtraci closed: done
      if (!awaiting) last_heard = Clock::now();
      awaiting = true;
    }
    if (fds[1].revents != 0) {
      const ssize_t got = ::recv(server_, buffer, sizeof(buffer), 0);
      if (got <= 0) return Fail("the server closed the connection");
      last_heard = Clock::now();
      if (!ForwardToClient(client, buffer, got)) return;
      awaiting = prefix_read_ > 0 || body_left_ > 0;
    }
  }
}

// Forwards the server's bytes, holding back each length prefix until it is known to be sane.
bool TraciRelay::ForwardToClient(int client, const char* data, std::int64_t size) {
  while (size > 0) {
    if (body_left_ > 0) {
      const std::int64_t part = std::min(size, body_left_);
      if (!SendAll(client, data, part)) return false;
      body_left_ -= part;
      data += part;
      size -= part;
      continue;
    }
    prefix_[prefix_read_++] = static_cast<unsigned char>(*data++);
    --size;
    if (prefix_read_ < 4) continue;
    prefix_read_ = 0;
    const std::int32_t length = static_cast<std::int32_t>(
        (std::uint32_t{prefix_[0]} << 24) | (std::uint32_t{prefix_[1]} << 16) |
        (std::uint32_t{prefix_[2]} << 8) | std::uint32_t{prefix_[3]});
    if (length <= 4 || length > kMaxMessageBytes) {
      std::ostringstream why;
      why << "the server sent a message of " << length << " bytes (a TraCI message has 5 .. "
          << kMaxMessageBytes << "): is it a TraCI server?";
      Fail(why.str());
      return false;
    }
    if (!SendAll(client, reinterpret_cast<const char*>(prefix_), 4)) return false;
    body_left_ = length - 4;
  }
  return true;
}

}  // namespace codiff::sim
