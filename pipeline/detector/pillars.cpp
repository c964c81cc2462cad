#include "pipeline/detector/pillars.h"

#include <algorithm>
#include <cmath>

namespace codiff::pipeline {

Pillarizer::Pillarizer(const GridConfig& grid)
    : grid_(grid),
      nx_(grid.nx()),
      ny_(grid.ny()),
      cell_to_pillar_(static_cast<std::size_t>(nx_) * ny_, -1) {}

void Pillarizer::Run(const float* x, const float* y, const float* z, const float* intensity,
                     std::size_t n, PillarBatch* out) {
  const int slots = grid_.max_points_per_pillar;
  const float inv = static_cast<float>(1.0 / grid_.pillar_size);
  const float x0 = static_cast<float>(grid_.x_min), y0 = static_cast<float>(grid_.y_min);
  const float z0 = static_cast<float>(grid_.z_min), z1 = static_cast<float>(grid_.z_max);
  const float nx = static_cast<float>(nx_), ny = static_cast<float>(ny_);
  out->pillars = 0;
  out->max_points = slots;
  out->features.assign(static_cast<std::size_t>(grid_.max_pillars) * slots * kPillarFeatures, 0.f);
  out->counts.assign(grid_.max_pillars, 0);
  out->cells.assign(grid_.max_pillars, 0);
  out->points_in_grid = 0;
  out->points_dropped = 0;

  // Pass 1: raw xyzi into the slots.
  for (std::size_t i = 0; i < n; ++i) {
    const float px = x[i], py = y[i], pz = z[i];
    const float fx = (px - x0) * inv, fy = (py - y0) * inv;
    // NaN fails every comparison and infinities fail the upper bounds: both are dropped here.
    if (!(fx >= 0.f && fx < nx && fy >= 0.f && fy < ny && pz >= z0 && pz < z1) ||
        !std::isfinite(intensity[i])) {
      ++out->points_dropped;
      continue;
    }
    const int ix = std::min(static_cast<int>(fx), nx_ - 1);
    const int iy = std::min(static_cast<int>(fy), ny_ - 1);
    ++out->points_in_grid;
    const int cell = iy * nx_ + ix;
    std::int32_t& pillar = cell_to_pillar_[cell];
    if (pillar < 0) {
      if (out->pillars == grid_.max_pillars) {
        ++out->points_dropped;
        continue;
      }
      pillar = out->pillars++;
      out->cells[pillar] = cell;
    }
    std::int32_t& count = out->counts[pillar];
    if (count == slots) {
      ++out->points_dropped;
      continue;
    }
    float* f = &out->features[(static_cast<std::size_t>(pillar) * slots + count) * kPillarFeatures];
    f[0] = px, f[1] = py, f[2] = pz, f[3] = intensity[i];
    ++count;
  }

  // Pass 2: offsets to the mean and to the pillar centre; reset the cell map.
  const float size = static_cast<float>(grid_.pillar_size);
  const float zc = 0.5f * (z0 + z1);
  for (int p = 0; p < out->pillars; ++p) {
    const int count = out->counts[p];
    float* base = &out->features[static_cast<std::size_t>(p) * slots * kPillarFeatures];
    float mx = 0.f, my = 0.f, mz = 0.f;
    for (int k = 0; k < count; ++k) {
      const float* point = base + static_cast<std::ptrdiff_t>(k) * kPillarFeatures;
      mx += point[0], my += point[1], mz += point[2];
    }
    mx /= count, my /= count, mz /= count;
    const int cell = out->cells[p];
    const int column = cell % nx_, row = cell / nx_;
    const float cx = x0 + (static_cast<float>(column) + 0.5f) * size;
    const float cy = y0 + (static_cast<float>(row) + 0.5f) * size;
    for (int k = 0; k < count; ++k) {
      float* f = base + static_cast<std::ptrdiff_t>(k) * kPillarFeatures;
      f[4] = f[0] - mx, f[5] = f[1] - my, f[6] = f[2] - mz;
      f[7] = f[0] - cx, f[8] = f[1] - cy, f[9] = f[2] - zc;
    }
    cell_to_pillar_[cell] = -1;
  }
}

}  // namespace codiff::pipeline
