#include "sim/traci_relay.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <string>

#include "sim/base/error.h"
#include "sim/base/process.h"
#include "tests/sim/fake_traci_server.h"

namespace codiff::sim {
namespace {

using testing::FakeTraciServer;

// A TraCI message: the 4-byte big-endian length (itself included), then the payload.
std::string Message(const std::string& payload) {
  const std::uint32_t length = static_cast<std::uint32_t>(payload.size() + 4);
  std::string bytes(4, '\0');
  for (int i = 0; i < 4; ++i) bytes[i] = static_cast<char>((length >> (24 - 8 * i)) & 0xff);
  return bytes + payload;
}

// libtraci's side: a plain connection to the relay.
int ConnectTo(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)), 0);
  return fd;
}

TEST(TraciRelay, ForwardsRequestsAndWellFormedAnswersUnchanged) {
  const std::string request = Message("get version");
  // An answer larger than one read of the relay, sent in two parts.
  const std::string answer = Message(std::string(200000, 'a') + "end");
  FakeTraciServer server([&](int fd) {
    EXPECT_EQ(FakeTraciServer::Receive(fd, request.size()), request);
    FakeTraciServer::Send(fd, answer.substr(0, 2));
    FakeTraciServer::Send(fd, answer.substr(2));
    EXPECT_EQ(FakeTraciServer::Receive(fd, request.size()), request);
    FakeTraciServer::Send(fd, answer);
    FakeTraciServer::Receive(fd, 1);  // stays until the relay hangs up
  });
  TraciRelay relay("127.0.0.1", server.port(), 0, 5.0);
  const int client = ConnectTo(relay.port());
  for (int round = 0; round < 2; ++round) {
    FakeTraciServer::Send(client, request);
    EXPECT_EQ(FakeTraciServer::Receive(client, answer.size()), answer);
  }
  ::close(client);
  EXPECT_EQ(relay.Failure(), "");
}

TEST(TraciRelay, AnImpossibleLengthCutsTheConnectionBeforeLibtraciReadsIt) {
  // 0xffffffff is -1: SUMO's socket code asserts on any length <= 4 and aborts the process.
  for (const std::string& prefix :
       {std::string(4, '\xff'), std::string("\0\0\0\4", 4), std::string("\x7f\xff\xff\xff", 4)}) {
    FakeTraciServer server([&](int fd) {
      FakeTraciServer::Receive(fd, 5);
      FakeTraciServer::Send(fd, prefix + "garbage");
      FakeTraciServer::Receive(fd, 1);  // until the relay hangs up
    });
    TraciRelay relay("127.0.0.1", server.port(), 0, 5.0);
    const int client = ConnectTo(relay.port());
    FakeTraciServer::Send(client, Message("x"));
    // Nothing of the bad message reaches libtraci: the connection just ends.
    EXPECT_EQ(FakeTraciServer::Receive(client, 100), "");
    ::close(client);
    EXPECT_NE(relay.Failure().find("the server sent a message of "), std::string::npos)
        << relay.Failure();
    EXPECT_NE(relay.Failure().find("is it a TraCI server?"), std::string::npos);
  }
}

TEST(TraciRelay, ARequestLeftUnansweredTimesOut) {
  FakeTraciServer server([](int fd) { FakeTraciServer::Receive(fd, 1 << 20); });
  TraciRelay relay("127.0.0.1", server.port(), 0, 0.3);
  const int client = ConnectTo(relay.port());
  const auto start = std::chrono::steady_clock::now();
  FakeTraciServer::Send(client, Message("step"));
  EXPECT_EQ(FakeTraciServer::Receive(client, 100), "");
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ::close(client);
  EXPECT_GE(waited, 0.3);
  EXPECT_EQ(relay.Failure(), "no answer within 0.3 s");
  EXPECT_TRUE(relay.TimedOut());
}

TEST(TraciRelay, AnIdleConnectionWithoutARequestDoesNotTimeOut) {
  // Between steps the client may think for as long as it likes.
  const std::string answer = Message("ok");
  FakeTraciServer server([&](int fd) {
    FakeTraciServer::Receive(fd, 5);
    FakeTraciServer::Send(fd, answer);
    FakeTraciServer::Receive(fd, 1);
  });
  TraciRelay relay("127.0.0.1", server.port(), 0, 0.2);
  const int client = ConnectTo(relay.port());
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  FakeTraciServer::Send(client, Message("x"));
  EXPECT_EQ(FakeTraciServer::Receive(client, answer.size()), answer);
  ::close(client);
  EXPECT_EQ(relay.Failure(), "");
}

TEST(TraciRelay, AnUnreachableServerIsAnError) {
  try {
    TraciRelay relay("127.0.0.1", FindFreeLoopbackPort(), 0, 1.0);
    FAIL() << "connected to a port nobody listens on";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "Connection refused");
  }
}

}  // namespace
}  // namespace codiff::sim
