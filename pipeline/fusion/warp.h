#pragma once
// Warping a sender's BEV feature map into the ego's frame, the first step of every intermediate
// fusion method (F-Cooper, AttFuse, V2VNet, V2X-ViT, CoAlign, CoDiff).
//
// Both maps share one grid: cell (ix, iy) covers x_min + [ix, ix + 1) · cell, y_min + [iy, iy + 1)
// · cell of its agent's ground frame G, stored [C, ny, nx] with y as rows (the detector's frozen
// feature interface, pipeline/detector/detector.h). For each ego cell centre p_e the warp reads
// the sender's map at p_s = X_s_e p_e by bilinear interpolation (grid_sample, align_corners
// false: the normalised coordinate ±1 is the outer edge of the border cells), with the affine
// map written in normalised coordinates u = (p − c) / h, c the grid's centre and h its half
// extent per axis — so the translation enters divided by h. Ego cells whose p_s falls outside
// the sender's grid read zeros and are marked invalid in the mask.
//
// Internal to the fusion module and its tests: it speaks torch.

#include <torch/torch.h>

#include "pipeline/calib/se2.h"
#include "pipeline/detector/detector_config.h"
#include "pipeline/fusion/intermediate.h"

namespace codiff::pipeline::fusion {

/// The BEV grid of a feature map: its extent in G and its shape.
struct FeatureGrid {
  double x_min = -48.0, x_max = 48.0, y_min = -48.0, y_max = 48.0;  ///< m
  std::int64_t nx = 120, ny = 120;                                  ///< cells
  /// The grid of a detector's backbone output at `stride` head cells per cell (1: the head's).
  static FeatureGrid OfDetector(const DetectorConfig& config, int stride = 1);
};

/// The 2×3 matrix θ of torch's affine_grid that maps an ego cell's normalised coordinates to the
/// sender's: X_e_s is the sender's G frame seen from the ego's.
Eigen::Matrix<double, 2, 3> NormalisedAffine(const calib::Pose2d& X_e_s, const FeatureGrid& grid);

struct WarpedFeatures {
  torch::Tensor features;  ///< [C, ny, nx] in the ego's frame
  torch::Tensor mask;      ///< [1, ny, nx] float: 1 where the sender's grid covers the ego cell
};

/// `features` [C, ny, nx] of the sender, warped into the ego's frame (differentiable in
/// `features`).
WarpedFeatures WarpToEgo(const torch::Tensor& features, const calib::Pose2d& X_e_s,
                         const FeatureGrid& grid);

/// `features` [C, ny, nx] on `grid` with each moving object's cells moved by its shift
/// (MoveObjects in intermediate.h says how); objects whose shift is zero stay as they are.
torch::Tensor MoveObjectCells(const torch::Tensor& features,
                              const std::vector<ObjectMotion>& motions, const FeatureGrid& grid,
                              double margin_m);

}  // namespace codiff::pipeline::fusion
