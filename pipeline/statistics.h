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

}  // namespace codiff::pipeline
