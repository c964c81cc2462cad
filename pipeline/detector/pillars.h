#pragma once
// Pillarisation (PointPillars §2.1): points of one sweep, in the ground frame G, binned into
// vertical columns of the BEV grid; each non-empty pillar keeps its first max_points_per_pillar
// points (input order) with the 10 features of OpenCOOD's PFN input:
//   x, y, z, intensity, offsets to the pillar's point mean (3), offsets to the pillar centre (x, y,
//   z).
// Pillars are numbered in order of their first point; beyond max_pillars new pillars are dropped.
// Padding slots are zero. Deterministic; allocation-free after the first call of a given size.

#include <cstdint>
#include <vector>

#include "pipeline/detector/detector_config.h"

namespace codiff::pipeline {

inline constexpr int kPillarFeatures = 10;

struct PillarBatch {
  int pillars = 0;
  int max_points = 0;                ///< slots per pillar
  std::vector<float> features;       ///< [pillars][max_points][kPillarFeatures]
  std::vector<std::int32_t> counts;  ///< [pillars] points kept
  std::vector<std::int32_t> cells;   ///< [pillars] iy * nx + ix
  std::int64_t points_in_grid = 0;   ///< accepted points (before the per-pillar cap)
  std::int64_t points_dropped = 0;   ///< outside the grid, non-finite, or beyond a cap
};

/// Reusable pillariser (holds the grid's cell → pillar index map).
class Pillarizer {
 public:
  explicit Pillarizer(const GridConfig& grid);

  /// `x, y, z, intensity`: n points in G. Non-finite points are dropped (counted).
  void Run(const float* x, const float* y, const float* z, const float* intensity, std::size_t n,
           PillarBatch* out);

 private:
  GridConfig grid_;
  int nx_, ny_;
  std::vector<std::int32_t> cell_to_pillar_;  ///< -1 where empty; reset after each run
};

}  // namespace codiff::pipeline
