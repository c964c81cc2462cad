#include "pipeline/detector/center_head.h"

#include <algorithm>
#include <cmath>
#include <tuple>

#include "sim/base/error.h"

namespace codiff::pipeline {

double GaussianRadius(double length_cells, double width_cells, double overlap) {
  // (l - r)(w - r)(1 + o) = 2 o l w  <=>  r² - (l + w) r + l w (1 - o) / (1 + o) = 0; the smaller
  // root is the shift at which the IoU falls to o.
  const double sum = length_cells + width_cells;
  const double product = length_cells * width_cells * (1 - overlap) / (1 + overlap);
  return 0.5 * (sum - std::sqrt(std::max(0.0, sum * sum - 4 * product)));
}

bool HeadCell(const DetectorConfig& config, double x, double y, int* ix, int* iy) {
  const double cell = config.head_cell();
  const double fx = std::floor((x - config.grid.x_min) / cell);
  const double fy = std::floor((y - config.grid.y_min) / cell);
  if (!(fx >= 0 && fx < config.head_nx() && fy >= 0 && fy < config.head_ny())) return false;
  *ix = static_cast<int>(fx);
  *iy = static_cast<int>(fy);
  return true;
}

void EncodeBox(const DetectorConfig& config, const Box3d& box, int ix, int iy, float* code) {
  const double cell = config.head_cell();
  const double xc = config.grid.x_min + (ix + 0.5) * cell;
  const double yc = config.grid.y_min + (iy + 0.5) * cell;
  code[0] = static_cast<float>((box.center.x() - xc) / cell);
  code[1] = static_cast<float>((box.center.y() - yc) / cell);
  code[2] = static_cast<float>(box.center.z());
  for (int k = 0; k < 3; ++k) code[3 + k] = static_cast<float>(std::log(box.size[k]));
  code[6] = static_cast<float>(std::sin(box.yaw));
  code[7] = static_cast<float>(std::cos(box.yaw));
}

Box3d DecodeBox(const DetectorConfig& config, const float* code, int ix, int iy) {
  const double cell = config.head_cell();
  Box3d b;
  b.center = {config.grid.x_min + (ix + 0.5 + code[0]) * cell,
              config.grid.y_min + (iy + 0.5 + code[1]) * cell, code[2]};
  for (int k = 0; k < 3; ++k) b.size[k] = std::exp(std::clamp(code[3 + k], -5.0f, 5.0f));
  b.yaw = std::atan2(static_cast<double>(code[6]), static_cast<double>(code[7]));
  return b;
}

namespace {

// Draws exp(-d² / 2σ²), σ = (2r + 1) / 6, over the disc of radius r around (cx, cy), keeping the
// larger of old and new values (two nearby objects keep both peaks).
void DrawGaussian(float* map, int nx, int ny, int cx, int cy, int radius) {
  const double sigma = (2 * radius + 1) / 6.0;
  for (int dy = -radius; dy <= radius; ++dy) {
    for (int dx = -radius; dx <= radius; ++dx) {
      const int x = cx + dx, y = cy + dy;
      if (x < 0 || x >= nx || y < 0 || y >= ny) continue;
      const float v = static_cast<float>(std::exp(-(dx * dx + dy * dy) / (2 * sigma * sigma)));
      float& cell = map[static_cast<std::size_t>(y) * nx + x];
      cell = std::max(cell, v);
    }
  }
}

// Cells within `radius` of (ix, iy) are don't-care: a box too sparse to learn from.
void MarkDontCare(int ix, int iy, int radius, int nx, int ny, std::vector<float>* care) {
  for (int dy = -radius; dy <= radius; ++dy) {
    for (int dx = -radius; dx <= radius; ++dx) {
      const int x = ix + dx, y = iy + dy;
      if (x >= 0 && x < nx && y >= 0 && y < ny && dx * dx + dy * dy <= radius * radius) {
        (*care)[static_cast<std::size_t>(y) * nx + x] = 0.0f;
      }
    }
  }
}

// Cell (x, y), at `flat`, regresses `box`.
void AddRegression(const DetectorConfig& config, const Box3d& box, int x, int y, std::size_t flat,
                   HeadTargets* t) {
  t->index.push_back(static_cast<std::int64_t>(flat));
  t->code.resize(t->code.size() + kBoxCode);
  EncodeBox(config, box, x, y, &t->code[t->code.size() - kBoxCode]);
}

// The free cells around each centre regress its box, so that a peak one cell off still decodes a
// trained box.
void AddNeighbours(const DetectorConfig& config,
                   const std::vector<std::tuple<const TrainingBox*, int, int>>& centres,
                   std::vector<bool>* taken, HeadTargets* t) {
  const int nx = config.head_nx(), ny = config.head_ny();
  const int r = config.head.regression_radius;
  for (const auto& [box, ix, iy] : centres) {
    for (int dy = -r; dy <= r; ++dy) {
      for (int dx = -r; dx <= r; ++dx) {
        const int x = ix + dx, y = iy + dy;
        if (x < 0 || x >= nx || y < 0 || y >= ny) continue;
        const std::size_t flat = static_cast<std::size_t>(y) * nx + x;
        if ((*taken)[flat]) continue;
        (*taken)[flat] = true;
        AddRegression(config, box->box, x, y, flat, t);
      }
    }
  }
}
}  // namespace

HeadTargets BuildTargets(const DetectorConfig& config, const std::vector<TrainingBox>& boxes) {
  const int nx = config.head_nx(), ny = config.head_ny();
  const std::size_t cells = static_cast<std::size_t>(nx) * ny;
  const double cell = config.head_cell();
  HeadTargets t;
  t.heatmap.assign(cells * config.groups(), 0.0f);
  t.care.assign(cells, 1.0f);
  std::vector<bool> taken(cells, false);
  std::vector<std::tuple<const TrainingBox*, int, int>> centres;
  for (const TrainingBox& b : boxes) {
    const int group = config.head.GroupOf(b.cls);
    if (group < 0) {
      throw MakeError("detector training: a box of class '", sim::ActorClassName(b.cls),
                      "' is in no class group of the head (head.groups)");
    }
    int ix = 0, iy = 0;
    if (!HeadCell(config, b.box.center.x(), b.box.center.y(), &ix, &iy)) continue;
    const int radius =
        std::max(config.head.min_radius,
                 static_cast<int>(GaussianRadius(b.box.size.x() / cell, b.box.size.y() / cell,
                                                 config.head.gaussian_overlap)));
    if (b.points < config.loss.min_points) {
      MarkDontCare(ix, iy, radius, nx, ny, &t.care);
      continue;
    }
    DrawGaussian(&t.heatmap[cells * group], nx, ny, ix, iy, radius);
    const std::size_t flat = static_cast<std::size_t>(iy) * nx + ix;
    if (taken[flat] || t.objects >= config.head.max_objects) continue;
    taken[flat] = true;
    AddRegression(config, b.box, ix, iy, flat, &t);
    ++t.objects;
    centres.emplace_back(&b, ix, iy);
  }
  AddNeighbours(config, centres, &taken, &t);
  // A peak stays cared for even if a faint neighbour's disc covered it.
  for (int k = 0; k < t.objects; ++k) t.care[t.index[k]] = 1.0f;
  return t;
}

}  // namespace codiff::pipeline
