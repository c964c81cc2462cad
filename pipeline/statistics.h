#pragma once
// Order statistics for the reports (detector coverage, calibration study, cooperative runs).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace codiff::pipeline {

/// The q-quantile (q in [0, 1]) as the element of rank round(q · (n − 1)); q = 0.5 is the upper
/// median v[n / 2]. 0 for an empty sample.
inline double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const std::size_t k = std::min(
      v.size() - 1, static_cast<std::size_t>(std::llround(q * static_cast<double>(v.size() - 1))));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

/// An episode bootstrap needs at least two episodes: resampling one episode gives it back every
/// time, an interval of zero width that would read as certainty. Below it the reports print no
/// interval, and a difference or a standing is "untested".
inline constexpr int kMinEpisodesForInterval = 2;
/// Whether `episodes` episodes give an interval (kMinEpisodesForInterval).
inline bool HasInterval(int episodes) { return episodes >= kMinEpisodesForInterval; }

}  // namespace codiff::pipeline
