#include "pipeline/detector/nms.h"

#include <algorithm>
#include <numeric>

namespace codiff::pipeline {

std::vector<int> RotatedNms(const std::vector<Box3d>& boxes, const std::vector<float>& scores,
                            double iou_threshold, int max_kept) {
  std::vector<int> order(boxes.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return scores[a] > scores[b]; });
  std::vector<int> kept;
  for (const int i : order) {
    if (max_kept > 0 && static_cast<int>(kept.size()) == max_kept) break;
    // Centres farther apart than the sum of the half-diagonals cannot overlap.
    const double ri = 0.5 * boxes[i].size.head<2>().norm();
    const bool suppressed = std::any_of(kept.begin(), kept.end(), [&](int k) {
      const double rk = 0.5 * boxes[k].size.head<2>().norm();
      if ((boxes[i].center.head<2>() - boxes[k].center.head<2>()).norm() > ri + rk) return false;
      return BevIou(boxes[i], boxes[k]) > iou_threshold;
    });
    if (!suppressed) kept.push_back(i);
  }
  return kept;
}

}  // namespace codiff::pipeline
