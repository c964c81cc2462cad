#include "sim/base/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

namespace codiff {

ProgressBar::ProgressBar(std::string label, std::int64_t total)
    : label_(std::move(label)),
      total_(total > 0 ? total : 1),
      tty_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_ - std::chrono::seconds(1)) {}

ProgressBar::~ProgressBar() {
  if (!finished_ && tty_) std::fputc('\n', stderr);
}

void ProgressBar::Update(std::int64_t done, const std::string& note) {
  done_ = done;
  const auto now = std::chrono::steady_clock::now();
  if (tty_) {
    if (now - last_draw_ < std::chrono::milliseconds(100)) return;
    last_draw_ = now;
    Draw(note);
  } else {
    const int decile = static_cast<int>(10 * done_ / total_);
    if (decile == last_decile_) return;
    last_decile_ = decile;
    Draw(note);
  }
}

void ProgressBar::Finish(const std::string& note) {
  if (finished_) return;
  const bool drawn = !tty_ && done_ == total_ && last_decile_ == 10;
  done_ = total_;
  if (!drawn) Draw(note);
  if (tty_) std::fputc('\n', stderr);
  finished_ = true;
}

void ProgressBar::Draw(const std::string& note) {
  // A caller that overruns its total still gets a full bar, never a write past its end.
  const double fraction =
      total_ > 0 ? std::clamp(static_cast<double>(done_) / total_, 0.0, 1.0) : 1.0;
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double eta = done_ > 0 && done_ < total_ ? elapsed * (total_ - done_) / done_ : 0.0;
  constexpr int kWidth = 30;
  std::string bar(kWidth, ' ');
  for (int i = 0; i < static_cast<int>(fraction * kWidth); ++i) bar[i] = '#';
  std::fprintf(stderr, "%s%s [%s] %lld/%lld  %.1fs elapsed, ETA %.1fs  %s%s", tty_ ? "\r" : "",
               label_.c_str(), bar.c_str(), static_cast<long long>(done_),
               static_cast<long long>(total_), elapsed, eta, note.c_str(), tty_ ? "\x1b[K" : "\n");
  std::fflush(stderr);
}

}  // namespace codiff
