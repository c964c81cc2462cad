#pragma once
// Targets of the centre head and its box code (after CenterPoint, Yin et al., and CenterNet, Zhou
// et al.). All boxes in the ground frame G.
//
// The head predicts on the head grid (DetectorConfig::head_nx × head_ny cells of head_cell() m;
// cell (ix, iy) has its centre at x_min + (ix + ½) cell, y_min + (iy + ½) cell; flat index
// iy * head_nx + ix). Per class group g a heatmap H_g whose local maxima are object centres; per
// cell the box code of the object centred there:
//   (x - x_c) / cell, (y - y_c) / cell, z, log l, log w, log h, sin θ, cos θ
// with (x_c, y_c) the cell's centre. The heading is regressed over the full circle (sin and cos),
// so no direction classifier is needed and a 180° flip is an error the loss sees.

#include <cstdint>
#include <vector>

#include "pipeline/bev_box.h"
#include "pipeline/detector/detector_config.h"
#include "sim/world_state.h"

namespace codiff::pipeline {

inline constexpr int kBoxCode = 8;

/// A ground-truth box for training, with its class and how many of this agent's points fall on it.
struct TrainingBox {
  Box3d box;
  int points = 0;
  sim::ActorClass cls = sim::ActorClass::kCar;
};

/// CenterNet's radius, in cells: the largest diagonal shift (r, r) of a box of l × w cells that
/// keeps its axis-aligned IoU with itself >= `overlap`:
///   (l - r)(w - r) / (2 l w - (l - r)(w - r)) = overlap.
double GaussianRadius(double length_cells, double width_cells, double overlap);

/// The cell holding a BEV point; false if it lies outside the head grid.
bool HeadCell(const DetectorConfig& config, double x, double y, int* ix, int* iy);

/// The box code (kBoxCode floats) of `box` against cell (ix, iy).
void EncodeBox(const DetectorConfig& config, const Box3d& box, int ix, int iy, float* code);
/// The inverse of EncodeBox; the heading is atan2(sin, cos), in (-π, π].
Box3d DecodeBox(const DetectorConfig& config, const float* code, int ix, int iy);

struct HeadTargets {
  std::vector<float> heatmap;  ///< [groups][head_ny][head_nx], in [0, 1]; 1 at each centre
  std::vector<float> care;  ///< [head_ny][head_nx]: 0 around faint boxes (not taught as background)
  /// Regression cells, flat: the objects' centre cells first (objects of them, in box order), then
  /// the cells within head.regression_radius of a centre that no other object took.
  std::vector<std::int64_t> index;
  std::vector<float> code;  ///< [index.size()][kBoxCode]: the box code of that cell's object
  int objects = 0;
};

/// Boxes with >= loss.min_points points become a Gaussian peak in their group's heatmap and
/// regression targets at their centre cell and its neighbours (the first of two boxes sharing a
/// cell wins; at most head.max_objects); boxes with fewer points mark their Gaussian's disc as
/// "don't care" in every heatmap. @throws codiff::Error if a box's class is in no group of
/// config.head.
HeadTargets BuildTargets(const DetectorConfig& config, const std::vector<TrainingBox>& boxes);

}  // namespace codiff::pipeline
