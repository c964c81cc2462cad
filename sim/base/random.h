#pragma once
// A small seeded random number generator whose streams are identical on every platform and
// standard library (std::*_distribution are not), so that a seed fixes every output byte.

#include <cmath>
#include <cstdint>

namespace codiff {

/// xoshiro256** seeded through SplitMix64.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) {
    for (auto& word : state_) {
      seed += 0x9e3779b97f4a7c15ULL;
      std::uint64_t z = seed;
      z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
      z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
      word = z ^ (z >> 31);
    }
  }

  std::uint64_t Next() {
    const std::uint64_t result = Rotl(state_[1] * 5, 7) * 9;
    const std::uint64_t t = state_[1] << 17;
    state_[2] ^= state_[0];
    state_[3] ^= state_[1];
    state_[1] ^= state_[2];
    state_[0] ^= state_[3];
    state_[2] ^= t;
    state_[3] = Rotl(state_[3], 45);
    return result;
  }

  /// Uniform in [0, 1).
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }

  /// Uniform integer in [0, n), n > 0 (Lemire's multiply-shift; bias < n / 2^64).
  std::uint64_t Below(std::uint64_t n) {
    __extension__ using Wide = unsigned __int128;
    return static_cast<std::uint64_t>((static_cast<Wide>(Next()) * n) >> 64);
  }

  /// Standard normal: Box–Muller, both values of each pair used (the second is kept for the next
  /// call), so one log, one sqrt and one sin/cos serve two draws.
  double Gaussian() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - Uniform();  // (0, 1]
    const double u2 = Uniform();
    const double radius = std::sqrt(-2.0 * std::log(u1));
    const double angle = 2.0 * M_PI * u2;
    spare_ = radius * std::sin(angle);
    has_spare_ = true;
    return radius * std::cos(angle);
  }

  /// Standard normal in single precision (Box–Muller on logf / sqrtf / sincosf, both values of
  /// each pair used): for per-point sensor noise, where float is all the precision there is.
  float GaussianFloat() {
    if (has_spare_float_) {
      has_spare_float_ = false;
      return spare_float_;
    }
    const float u1 = 1.0f - static_cast<float>(Next() >> 40) * 0x1.0p-24f;  // (0, 1]
    const float u2 = static_cast<float>(Next() >> 40) * 0x1.0p-24f;
    const float radius = std::sqrt(-2.0f * std::log(u1));
    const float angle = 6.28318530718f * u2;
    spare_float_ = radius * std::sin(angle);
    has_spare_float_ = true;
    return radius * std::cos(angle);
  }

  /// Laplace(0, b = 1): inverse CDF of a uniform.
  double Laplace() {
    double u = Uniform() - 0.5;
    while (u == -0.5) u = Uniform() - 0.5;  // keep log() finite
    return -std::copysign(1.0, u) * std::log(1.0 - 2.0 * std::fabs(u));
  }

 private:
  static std::uint64_t Rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t state_[4] = {};
  double spare_ = 0.0;
  bool has_spare_ = false;
  float spare_float_ = 0.0f;
  bool has_spare_float_ = false;
};

}  // namespace codiff
