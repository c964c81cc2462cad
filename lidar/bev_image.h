#pragma once
// A bird's-eye picture of one agent's sweep: points coloured by label (each actor its own hue,
// static classes in fixed colours), ground-truth boxes of the actors around it (solid when the
// sweep hit them, thin when not), the sensor at the centre, range rings every 20 m.

#include <string>
#include <utility>
#include <vector>

#include "lidar/point_cloud.h"
#include "sim/world_state.h"

namespace codiff::lidar {

/// A box drawn over the picture (e.g. a detection), in the sensor frame.
struct BevOverlayBox {
  double x = 0, y = 0, length = 0, width = 0, yaw = 0;  ///< m, rad
  double score = 0;                                     ///< printed beside it when > 0
};

struct BevOptions {
  double half_extent = 60.0;           ///< m shown on each side of the sensor
  int pixels = 1200;                   ///< image side
  std::vector<BevOverlayBox> overlay;  ///< drawn in orange over the ground truth
  /// A polyline in the sensor frame (a planned path), drawn in cyan, with `marks` (conflict
  /// points) as yellow rings.
  std::vector<std::pair<double, double>> path, marks;
  std::string caption;  ///< second line of text, top left
};

/// The picture as PNG bytes. `actors` are in the world frame; the picture is in the sensor frame
/// (x up).
std::string EncodeBevPng(const PointCloud& cloud, const std::vector<sim::Actor>& actors,
                         const BevOptions& options = {});

/// Writes EncodeBevPng's picture atomically. @throws codiff::Error if the file cannot be written.
void WriteBevPng(const std::string& path, const PointCloud& cloud,
                 const std::vector<sim::Actor>& actors, const BevOptions& options = {});

}  // namespace codiff::lidar
