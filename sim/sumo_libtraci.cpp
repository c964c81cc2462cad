// The TraCI backend: the same API as libsumo, over a socket to a sumo server.
#include <libsumo/libtraci.h>

#include <csignal>
#include <iostream>
#include <sstream>

#include "sim/sumo_session_impl.h"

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
                                          const std::vector<std::string>& arguments) {
  IgnoreSigpipe();
  // Both paths retry, printing each attempt on stdout: captured, as stdout may be a JSONL stream.
  CaptureStdout capture;
  if (port == 0) {
    std::vector<std::string> command{"sumo"};
    command.insert(command.end(), arguments.begin(), arguments.end());
    Guard("traci", "starting a sumo server", [&] { libtraci::Simulation::start(command); });
    return std::make_unique<SessionImpl>("traci");
  }
  try {
    libtraci::Simulation::init(port, kConnectRetries, host);
  } catch (const std::exception& e) {
    // The last attempt's own error is often masked by libtraci's cleanup (a send on the dead
    // socket): prefer the reason it printed for the attempts before.
    std::string reason = capture.LastReason();
    if (reason.empty())
      reason = CaptureStdout::Reason(std::string("Could not connect ") + e.what());
    throw MakeError("cannot connect to SUMO at ", host, ":", port,
                    " (sumo.host, sumo.port): ", reason, " (", kConnectRetries + 1, " attempts in ",
                    kConnectRetries, " s; is `sumo --remote-port ", port, "` running?)");
  }
  return std::make_unique<SessionImpl>("traci");
}

}  // namespace codiff::sim
