#pragma once
// The config checks the tracker and the planner share: each throws
// "<source>: <kind> field '<field>' must be ..., got <value>" (kind: tracker | planner).

#include <cmath>
#include <string>

#include "sim/base/error.h"

namespace codiff::pipeline::drive {

inline void RequirePositive(const std::string& source, const char* kind, const char* field,
                            double value) {
  if (!(value > 0.0) || !std::isfinite(value)) {
    throw MakeError(source, ": ", kind, " field '", field, "' must be positive and finite, got ",
                    value);
  }
}

inline void RequireNonNegative(const std::string& source, const char* kind, const char* field,
                               double value) {
  if (!(value >= 0.0) || !std::isfinite(value)) {
    throw MakeError(source, ": ", kind, " field '", field, "' must be finite and >= 0, got ",
                    value);
  }
}

}  // namespace codiff::pipeline::drive
