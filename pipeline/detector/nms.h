#pragma once
// Rotated non-maximum suppression in the BEV (exact IoU of pipeline/bev_box.h).

#include <vector>

#include "pipeline/bev_box.h"

namespace codiff::pipeline {

/// Indices of the boxes kept, by descending score: a box is dropped when its BEV IoU with a kept
/// box of higher score exceeds `iou_threshold`. At most `max_kept` (0 = no limit). Ties in score
/// keep the input order.
std::vector<int> RotatedNms(const std::vector<Box3d>& boxes, const std::vector<float>& scores,
                            double iou_threshold, int max_kept = 0);

}  // namespace codiff::pipeline
