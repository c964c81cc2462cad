#pragma once
// A progress bar on stderr for long loops: redrawn in place (at most 10 times a second) on a
// terminal, and as a plain line every 10 % when stderr is a file or a CI log.

#include <chrono>
#include <cstdint>
#include <string>

namespace codiff {

class ProgressBar {
 public:
  ProgressBar(std::string label, std::int64_t total);
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;
  ProgressBar(ProgressBar&&) = delete;
  ProgressBar& operator=(ProgressBar&&) = delete;

  /// Marks `done` units complete; `note` (e.g. "loss 0.31") is shown after the counts.
  void Update(std::int64_t done, const std::string& note = "");
  /// Draws the final state and ends the line.
  void Finish(const std::string& note = "");

 private:
  void Draw(const std::string& note);

  std::string label_;
  std::int64_t total_;
  std::int64_t done_ = 0;
  bool tty_;
  bool finished_ = false;
  int last_decile_ = -1;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace codiff
