#pragma once
// Anchors on the head's BEV grid, the residual box encoding of SECOND/PointPillars, and the
// assignment of ground truth to anchors (PointPillars, Lang et al.; SECOND, Yan et al.). All boxes
// in the ground frame G.
//
// Anchor k = (iy * head_nx + ix) * anchors_per_cell + a sits at the centre of head cell (ix, iy)
// with yaw anchors.yaws[a]; the network's outputs are laid out in the same order.
// Encoding of a box g against anchor a (d = sqrt(l_a² + w_a²)):
//   (x_g - x_a)/d, (y_g - y_a)/d, (z_g - z_a)/h_a, log(l_g/l_a), log(w_g/w_a), log(h_g/h_a), θ_g -
//   θ_a
// The heading is learnt modulo π (the loss sees sin of the difference); a two-bin direction
// classifier picks the half-turn, with the bin boundary at kDirectionOffset.

#include <cstdint>
#include <vector>

#include "pipeline/bev_box.h"
#include "pipeline/detector/detector_config.h"

namespace codiff::pipeline {

inline constexpr int kBoxCode = 7;
inline constexpr double kDirectionOffset = 0.78539816339744831;  ///< π/4: away from grid headings

struct Anchors {
  int count = 0;
  std::vector<Box3d> boxes;  ///< [count]
};

Anchors MakeAnchors(const DetectorConfig& config);

/// A ground-truth box for training, with how many of this agent's points fall on it.
struct TrainingBox {
  Box3d box;
  int points = 0;
};

struct AnchorTargets {
  std::vector<float> labels;            ///< [count]: 1 positive, 0 negative, -1 ignored
  std::vector<float> regression;        ///< [count * 7]: encoded target (positives only)
  std::vector<std::int64_t> direction;  ///< [count]: 0/1 (positives only)
  int positives = 0;
};

/// Positives: axis-aligned BEV IoU >= positive_iou with a box of >= loss.min_points points, plus
/// each such box's best anchor; negatives: IoU < negative_iou with every box (including those with
/// fewer points, whose surroundings are ignored instead of being taught as background).
AnchorTargets AssignTargets(const DetectorConfig& config, const Anchors& anchors,
                            const std::vector<TrainingBox>& boxes);

/// The regression code (kBoxCode floats) of ground-truth box `g` against anchor `a`.
void EncodeBox(const Box3d& g, const Box3d& a, float* code);
/// `direction`: the classifier's bin (0/1); the regressed yaw is folded into that half-turn.
Box3d DecodeBox(const float* code, const Box3d& anchor, int direction);
int DirectionBin(double yaw);

/// Axis-aligned BEV IoU of the boxes' enclosing rectangles (the assignment metric).
double StandupIou(const Box3d& a, const Box3d& b);

}  // namespace codiff::pipeline
