#include "pipeline/detector/pillars.h"

#include <algorithm>
#include <cmath>

namespace codiff::pipeline {

namespace {

// The grid as pass 1 reads it: its bounds and inverse pillar size in float, its cells and caps.
struct GridBounds {
  GridBounds(const GridConfig& grid, int cells_x, int cells_y)
      : inv(static_cast<float>(1.0 / grid.pillar_size)),
        x0(static_cast<float>(grid.x_min)),
        y0(static_cast<float>(grid.y_min)),
        z0(static_cast<float>(grid.z_min)),
        z1(static_cast<float>(grid.z_max)),
        nx_cells(cells_x),
        ny_cells(cells_y),
        nx(static_cast<float>(nx_cells)),
        ny(static_cast<float>(ny_cells)),
        slots(grid.max_points_per_pillar),
        max_pillars(grid.max_pillars) {}

  float inv, x0, y0, z0, z1;
  int nx_cells, ny_cells;
  float nx, ny;
  int slots, max_pillars;
};

// Empties `out` for a run: every slot zero, no pillars, no points counted.
inline void ResetBatch(const GridConfig& grid, PillarBatch* out) {
  const int slots = grid.max_points_per_pillar;
  out->pillars = 0;
  out->max_points = slots;
  out->features.assign(static_cast<std::size_t>(grid.max_pillars) * slots * kPillarFeatures, 0.f);
  out->counts.assign(grid.max_pillars, 0);
  out->cells.assign(grid.max_pillars, 0);
  out->points_in_grid = 0;
  out->points_dropped = 0;
}

// Pass 1: each point's raw xyzi into a free slot of its cell's pillar, opening pillars in the
// order their first points come; `cell_to_pillar` maps a cell to its pillar (-1: none yet).
inline void FillSlots(const GridBounds& g, const float* x, const float* y, const float* z,
                      const float* intensity, std::size_t n, std::int32_t* cell_to_pillar,
                      PillarBatch* out) {
  for (std::size_t i = 0; i < n; ++i) {
    const float px = x[i], py = y[i], pz = z[i];
    const float fx = (px - g.x0) * g.inv, fy = (py - g.y0) * g.inv;
    // NaN fails every comparison and infinities fail the upper bounds: both are dropped here.
    if (!(fx >= 0.f && fx < g.nx && fy >= 0.f && fy < g.ny && pz >= g.z0 && pz < g.z1) ||
        !std::isfinite(intensity[i])) {
      ++out->points_dropped;
      continue;
    }
    const int ix = std::min(static_cast<int>(fx), g.nx_cells - 1);
    const int iy = std::min(static_cast<int>(fy), g.ny_cells - 1);
    ++out->points_in_grid;
    const int cell = iy * g.nx_cells + ix;
    std::int32_t& pillar = cell_to_pillar[cell];
    if (pillar < 0) {
      if (out->pillars == g.max_pillars) {
        ++out->points_dropped;
        continue;
      }
      pillar = out->pillars++;
      out->cells[pillar] = cell;
    }
    std::int32_t& count = out->counts[pillar];
    if (count == g.slots) {
      ++out->points_dropped;
      continue;
    }
    float* f =
        &out->features[(static_cast<std::size_t>(pillar) * g.slots + count) * kPillarFeatures];
    f[0] = px, f[1] = py, f[2] = pz, f[3] = intensity[i];
    ++count;
  }
}

// Pass 2: each point's offsets to its pillar's mean and centre; resets the cell map.
inline void AddOffsets(const GridConfig& grid, int nx_cells, std::int32_t* cell_to_pillar,
                       PillarBatch* out) {
  const int slots = grid.max_points_per_pillar;
  const float x0 = static_cast<float>(grid.x_min), y0 = static_cast<float>(grid.y_min);
  const float z0 = static_cast<float>(grid.z_min), z1 = static_cast<float>(grid.z_max);
  const float size = static_cast<float>(grid.pillar_size);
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
    const int column = cell % nx_cells, row = cell / nx_cells;
    const float cx = x0 + (static_cast<float>(column) + 0.5f) * size;
    const float cy = y0 + (static_cast<float>(row) + 0.5f) * size;
    for (int k = 0; k < count; ++k) {
      float* f = base + static_cast<std::ptrdiff_t>(k) * kPillarFeatures;
      f[4] = f[0] - mx, f[5] = f[1] - my, f[6] = f[2] - mz;
      f[7] = f[0] - cx, f[8] = f[1] - cy, f[9] = f[2] - zc;
    }
    cell_to_pillar[cell] = -1;
  }
}

}  // namespace

Pillarizer::Pillarizer(const GridConfig& grid)
    : grid_(grid),
      nx_(grid.nx()),
      ny_(grid.ny()),
      cell_to_pillar_(static_cast<std::size_t>(nx_) * ny_, -1) {}

void Pillarizer::Run(const float* x, const float* y, const float* z, const float* intensity,
                     std::size_t n, PillarBatch* out) {
  ResetBatch(grid_, out);
  FillSlots(GridBounds(grid_, nx_, ny_), x, y, z, intensity, n, cell_to_pillar_.data(), out);
  AddOffsets(grid_, nx_, cell_to_pillar_.data(), out);
}

}  // namespace codiff::pipeline
