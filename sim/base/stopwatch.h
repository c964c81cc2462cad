#pragma once
// Wall time since construction, for the per-stage timings that reports print beside their
// numbers (benchmarks time whole programs; see tools/bench).

#include <chrono>

namespace codiff {

class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  double Milliseconds() const {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_)
        .count();
  }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace codiff
