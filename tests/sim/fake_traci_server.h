#pragma once
// A TCP server on a loopback port that accepts one connection and does whatever a test says with
// it: the misbehaving TraCI servers the relay must survive.

#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <functional>
#include <stdexcept>
#include <string>
#include <thread>

namespace codiff::testing {

class FakeTraciServer {
 public:
  /// `serve(fd)` runs on its own thread with the accepted connection, which is closed after it.
  explicit FakeTraciServer(std::function<void(int)> serve) {
    listener_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t length = sizeof(address);
    if (::bind(listener_, reinterpret_cast<sockaddr*>(&address), length) != 0 ||
        ::listen(listener_, 1) != 0 ||
        ::getsockname(listener_, reinterpret_cast<sockaddr*>(&address), &length) != 0) {
      throw std::runtime_error("fake server: cannot listen");
    }
    port_ = ntohs(address.sin_port);
    thread_ = std::thread([this, serve] {
      const int connection = ::accept(listener_, nullptr, nullptr);
      if (connection < 0) return;
      serve(connection);
      ::close(connection);
    });
  }
  ~FakeTraciServer() {
    ::shutdown(listener_, SHUT_RDWR);  // ends an accept() still waiting
    thread_.join();
    ::close(listener_);
  }
  FakeTraciServer(const FakeTraciServer&) = delete;
  FakeTraciServer& operator=(const FakeTraciServer&) = delete;

  int port() const { return port_; }

  /// Reads whatever arrives until the peer closes or `bytes` have come.
  static std::string Receive(int fd, std::size_t bytes) {
    std::string got;
    char buffer[4096];
    while (got.size() < bytes) {
      const ssize_t n = ::recv(fd, buffer, std::min(sizeof(buffer), bytes - got.size()), 0);
      if (n <= 0) break;
      got.append(buffer, static_cast<std::size_t>(n));
    }
    return got;
  }

  static void Send(int fd, const std::string& bytes) {
    ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
  }

 private:
  int listener_ = -1;
  int port_ = 0;
  std::thread thread_;
};

}  // namespace codiff::testing
