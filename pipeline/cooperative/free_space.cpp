#include "pipeline/cooperative/free_space.h"

#include <algorithm>
#include <cmath>

namespace codiff::pipeline {

FreeSpaceMap::FreeSpaceMap(const lidar::PointCloud& sweep, double sensor_height,
                           const FreeSpaceConfig& config, const Box3d* self)
    : config_(config),
      sensor_height_(sensor_height),
      side_(static_cast<int>(std::ceil(2 * config.extent / config.cell))) {
  const std::size_t cells = static_cast<std::size_t>(side_) * side_;
  occupied_.assign(cells, 0);
  low_.assign(cells, std::numeric_limits<float>::infinity());
  high_.assign(cells, -std::numeric_limits<float>::infinity());
  for (std::size_t i = 0; i < sweep.size(); ++i) {
    const double x = sweep.x[i], y = sweep.y[i], height = sweep.z[i] + sensor_height;
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(height)) continue;
    if (height >= config_.body_low && height <= config_.object_high) {
      const int index = Index(x, y);
      if (index >= 0) occupied_[index] = 1;
    }
    Cross(0, 0, sensor_height, x, y, height);
  }
  if (self != nullptr) {
    ForCells(*self, [&](double x, double y) { occupied_[Index(x, y)] = 1; });
  }
  MeasureClearance();
}

namespace {

// Chessboard distance, in cells, to the nearest cell where `source` holds (255: that far or
// more), by the classic two passes: each cell takes the smallest of its already visited
// neighbours plus one, first from the top left, then from the bottom right. Exact for the
// chessboard metric. The cells beyond the map are no sources.
template <typename Source>
std::vector<std::uint8_t> ChessboardDistance(int n, Source&& source) {
  std::vector<std::uint8_t> d(static_cast<std::size_t>(n) * n, 255);
  for (int i = 0; i < n * n; ++i) {
    if (source(i)) d[i] = 0;
  }
  const auto at = [&](int v, int u) {
    return v < 0 || u < 0 || v >= n || u >= n ? 255 : static_cast<int>(d[v * n + u]);
  };
  const auto relax = [&](int v, int u, int step) {
    const int best =
        std::min({static_cast<int>(d[v * n + u]), at(v, u - step) + 1, at(v - step, u - 1) + 1,
                  at(v - step, u) + 1, at(v - step, u + 1) + 1});
    d[v * n + u] = static_cast<std::uint8_t>(std::min(best, 255));
  };
  for (int v = 0; v < n; ++v) {
    for (int u = 0; u < n; ++u) relax(v, u, +1);
  }
  for (int v = n - 1; v >= 0; --v) {
    for (int u = n - 1; u >= 0; --u) relax(v, u, -1);
  }
  return d;
}

}  // namespace

void FreeSpaceMap::MeasureClearance() {
  to_occupied_ = ChessboardDistance(side_, [&](int i) { return occupied_[i] != 0; });
}

template <typename Visit>
void FreeSpaceMap::ForCells(const Box3d& box, Visit&& visit) const {
  const bool sane = box.center.allFinite() && box.size.allFinite() && std::isfinite(box.yaw) &&
                    box.size.head<2>().maxCoeff() <= 2 * config_.extent;
  if (!sane) return;
  const std::array<Eigen::Vector2d, 4> corners = BevCorners(box);
  double x_lo = corners[0].x(), x_hi = x_lo, y_lo = corners[0].y(), y_hi = y_lo;
  for (const Eigen::Vector2d& c : corners) {
    x_lo = std::min(x_lo, c.x()), x_hi = std::max(x_hi, c.x());
    y_lo = std::min(y_lo, c.y()), y_hi = std::max(y_hi, c.y());
  }
  // Cell centres, on the map's grid (cell k spans -extent + [k, k + 1) * cell).
  const double cell = config_.cell, c = std::cos(box.yaw), s = std::sin(box.yaw);
  const auto first = [&](double lo) {
    return -config_.extent + (std::floor((lo + config_.extent) / cell) + 0.5) * cell;
  };
  bool any = false;
  const double y_first = first(y_lo), x_first = first(x_lo);
  for (int iy = 0; y_first + iy * cell <= y_hi; ++iy) {
    const double y = y_first + iy * cell;
    for (int ix = 0; x_first + ix * cell <= x_hi; ++ix) {
      const double x = x_first + ix * cell;
      const double dx = x - box.center.x(), dy = y - box.center.y();
      if (std::abs(c * dx + s * dy) > box.size.x() / 2) continue;
      if (std::abs(-s * dx + c * dy) > box.size.y() / 2) continue;
      if (Index(x, y) < 0) continue;
      any = true;
      visit(x, y);
    }
  }
  if (!any && Index(box.center.x(), box.center.y()) >= 0) visit(box.center.x(), box.center.y());
}

// Marks the cells the beam from (x0, y0, z0) to the return (x1, y1, z1) crossed at body height.
void FreeSpaceMap::Cross(double x0, double y0, double z0, double x1, double y1, double z1) {
  const double range = std::hypot(x1 - x0, y1 - y0);
  if (range < 2 * config_.end_margin) return;
  const double s_max = 1.0 - config_.end_margin / range;
  double s0 = 0.0, s1 = s_max;
  if (std::abs(z1 - z0) < 1e-9) {
    if (z0 < config_.body_low || z0 > config_.body_high) return;
  } else {
    double sa = (config_.body_low - z0) / (z1 - z0), sb = (config_.body_high - z0) / (z1 - z0);
    if (sa > sb) std::swap(sa, sb);
    s0 = std::max(s0, sa);
    s1 = std::min(s1, sb);
  }
  // Only where the beam passes through a cell's core (within core * cell of its centre on both
  // axes): a beam grazing an object's side crosses the object's edge cells, but not their cores.
  const double half_core = config_.core * config_.cell;
  const double ds = std::max(half_core, 0.02) / range;
  for (int k = 0; s0 + k * ds <= s1; ++k) {
    const double s = s0 + k * ds;
    const double x = x0 + s * (x1 - x0), y = y0 + s * (y1 - y0);
    const int index = Index(x, y);
    if (index < 0) continue;
    const double u = (x + config_.extent) / config_.cell, v = (y + config_.extent) / config_.cell;
    const double du = (u - std::floor(u) - 0.5) * config_.cell;
    const double dv = (v - std::floor(v) - 0.5) * config_.cell;
    if (std::abs(du) > half_core || std::abs(dv) > half_core) continue;
    const float height = static_cast<float>(z0 + s * (z1 - z0));
    low_[index] = std::min(low_[index], height);
    high_[index] = std::max(high_[index], height);
  }
}

int FreeSpaceMap::Index(double x, double y) const {
  if (!std::isfinite(x) || !std::isfinite(y)) return -1;
  const double u = (x + config_.extent) / config_.cell, v = (y + config_.extent) / config_.cell;
  if (u < 0 || v < 0 || u >= side_ || v >= side_) return -1;
  return static_cast<int>(v) * side_ + static_cast<int>(u);
}

FreeSpaceMap::Cell FreeSpaceMap::At(double x, double y) const {
  const int index = Index(x, y);
  if (index < 0) return Cell::kUnknown;
  if (occupied_[index]) return Cell::kOccupied;
  return high_[index] >= low_[index] ? Cell::kFree : Cell::kUnknown;
}

bool FreeSpaceMap::Refutes(double x, double y, int clearance) const {
  if (At(x, y) != Cell::kFree) return false;
  return to_occupied_[Index(x, y)] > clearance;
}

bool FreeSpaceMap::RefutesPoint(double x, double y, double height, int margin) const {
  if (!Refutes(x, y, std::max(config_.point_clearance, margin))) return false;
  const int index = Index(x, y);
  return height >= low_[index] - config_.height_slack &&
         height <= high_[index] + config_.height_slack;
}

FreeSpaceMap::BoxEvidence FreeSpaceMap::Evaluate(const Box3d& box, int margin) const {
  BoxEvidence e;
  ForCells(box, [&](double x, double y) {
    ++e.cells;
    const Cell cell = At(x, y);
    e.observed += cell != Cell::kUnknown ? 1 : 0;
    e.occupied += cell == Cell::kOccupied ? 1 : 0;
    e.refuted += Refutes(x, y, std::max(config_.box_clearance, margin)) ? 1 : 0;
  });
  return e;
}

}  // namespace codiff::pipeline
