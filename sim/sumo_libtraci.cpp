// The TraCI backend: the same API as libsumo, over a socket to a sumo server.
#include <libsumo/libtraci.h>

#include <csignal>
#include <iostream>
#include <memory>
#include <sstream>

#include "sim/sumo_session_impl.h"
#include "sim/traci_relay.h"

namespace codiff::sim {

namespace {

constexpr int kConnectRetries = 10;  // libtraci waits 1 s between attempts

// libtraci sends with plain send(): a refused or dropped connection raises SIGPIPE, which kills
// the process silently (exit 141) before its exception can be reported. Ignored, the same
// failure is an EPIPE error that Guard turns into a codiff::Error.
void IgnoreSigpipe() { std::signal(SIGPIPE, SIG_IGN); }

// libtraci prints each failed attempt on stdout, where `codiff traffic` writes its JSONL: collect
// those lines instead, and report the last reason in the error.
class CaptureStdout {
 public:
  CaptureStdout() : saved_(std::cout.rdbuf(text_.rdbuf())) {}
  ~CaptureStdout() { std::cout.rdbuf(saved_); }
  CaptureStdout(const CaptureStdout&) = delete;
  CaptureStdout& operator=(const CaptureStdout&) = delete;

  /// The reason of the last failed attempt ("Connection refused"), or "" if none was printed.
  std::string LastReason() const { return Reason(text_.str()); }

  /// "... tcpip::Socket::connect() @ connect: Connection refused" -> "Connection refused".
  static std::string Reason(std::string text) {
    while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
    const std::size_t line = text.rfind("Could not connect");
    if (line == std::string::npos) return "";
    text = text.substr(line, text.find('\n', line) - line);
    for (const std::string marker : {"@ connect: ", "@ "}) {
      const std::size_t at = text.rfind(marker);
      if (at != std::string::npos) return text.substr(at + marker.size());
    }
    return text;
  }

 private:
  std::ostringstream text_;
  std::streambuf* saved_;
};

}  // namespace

std::unique_ptr<SumoSession> ConnectTraci(const std::string& host, int port,
                                          const std::vector<std::string>& arguments,
                                          double answer_timeout_s) {
  IgnoreSigpipe();
  // Both paths retry, printing each attempt on stdout: captured, as stdout may be a JSONL stream.
  CaptureStdout capture;
  if (port == 0) {
    std::vector<std::string> command{"sumo"};
    command.insert(command.end(), arguments.begin(), arguments.end());
    Guard("traci", "starting a sumo server", [&] { libtraci::Simulation::start(command); });
    return std::make_unique<SessionImpl>("traci");
  }
  const std::string where = host + ":" + std::to_string(port);
  std::shared_ptr<TraciRelay> relay;
  try {
    relay = std::make_shared<TraciRelay>(host, port, kConnectRetries, answer_timeout_s);
  } catch (const Error& e) {
    throw MakeError("cannot connect to SUMO at ", where, " (sumo.host, sumo.port): ", e.what(),
                    " (", kConnectRetries + 1, " attempts in ", kConnectRetries,
                    " s; is `sumo --remote-port ", port, "` running?)");
  }
  auto failure = [relay, where]() -> std::string {
    const std::string why = relay->Failure();
    if (why.empty()) return why;
    return "SUMO at " + where + ": " + why + (relay->TimedOut() ? " (sumo.timeout)" : "");
  };
  try {
    libtraci::Simulation::init(relay->port(), 0, "127.0.0.1");
  } catch (const std::exception& e) {
    const std::string why = failure();
    if (why.empty()) {
      throw MakeError("SUMO at ", where, " does not answer as a TraCI server: ", e.what(),
                      " (sumo.host, sumo.port)");
    }
    throw MakeError(why, relay->TimedOut() ? "" : " (sumo.host, sumo.port)");
  }
  return std::make_unique<SessionImpl>("traci", failure);
}

}  // namespace codiff::sim
