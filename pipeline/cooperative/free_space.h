#pragma once
// What the ego's own sweep proves about the space around it, for checking what others send.
// A LiDAR return at range r means the beam crossed empty space up to r: every bird's-eye cell whose
// core the beam crossed while it was at the height of a vehicle's body (0.3–1.3 m above the road)
// cannot hold a vehicle, and no solid point can sit there at the heights the beam crossed. Cells
// with a return between 0.3 and 2.5 m above the road are occupied; cells no beam crossed low enough
// are unknown (shadows, beyond the range, above the ego's own roof).
//
// Frame: the ego's LiDAR frame L (x forward, y left, z up), metres; the road at z = -sensor height.

#include <cstdint>
#include <limits>
#include <vector>

#include "lidar/point_cloud.h"
#include "pipeline/bev_box.h"

namespace codiff::pipeline {

struct FreeSpaceConfig {
  double cell = 0.4;          ///< m, side of a bird's-eye cell
  double extent = 56.0;       ///< m: the map covers [-extent, extent]² around the sensor
  double body_low = 0.3;      ///< m above the road: a vehicle's body blocks beams from here...
  double body_high = 1.3;     ///< ... to here
  double object_high = 2.5;   ///< m: returns from body_low up to this height occupy their cell
  double end_margin = 0.6;    ///< m short of each return that is not claimed free
  double core = 0.25;         ///< a beam frees a cell when within core * cell of its centre
  double height_slack = 0.3;  ///< m: a point refuted by a beam must lie this close to its height
  int box_clearance = 1;      ///< cells: a box cell is refuted with no occupied cell this near
  int point_clearance = 2;    ///< cells: the same for a point
  template <class A>
  void Serialize(A* a) {
    a->Visit("cell", &cell);
    a->Visit("extent", &extent);
    a->Visit("body_low", &body_low);
    a->Visit("body_high", &body_high);
    a->Visit("object_high", &object_high);
    a->Visit("end_margin", &end_margin);
    a->Visit("core", &core);
    a->Visit("height_slack", &height_slack);
    a->Visit("box_clearance", &box_clearance);
    a->Visit("point_clearance", &point_clearance);
  }
};

class FreeSpaceMap {
 public:
  enum class Cell : std::uint8_t { kUnknown, kFree, kOccupied };

  /// From the ego's sweep (in L) and its sensor's height above the road (m). `self` (in L, or
  /// null) is the ego's own vehicle, which its sensor never sees: its footprint is occupied.
  FreeSpaceMap(const lidar::PointCloud& sweep, double sensor_height,
               const FreeSpaceConfig& config = {}, const Box3d* self = nullptr);

  Cell At(double x, double y) const;

  /// Free, with no occupied cell within `clearance` cells (Chebyshev): a claim of a solid object
  /// here contradicts the ego's sensing even if the claim is off by up to that many cells.
  bool Refutes(double x, double y, int clearance) const;

  /// Whether a solid point at (x, y) and `height` m above the road contradicts the sweep:
  /// Refutes(x, y, max(point_clearance, margin)) and an ego beam crossed the cell within
  /// height_slack of that height. `margin`: how many cells the point's place is uncertain by.
  bool RefutesPoint(double x, double y, double height, int margin = 0) const;

  /// The cells whose centres lie in a box's footprint (box in L; at least the centre's cell).
  struct BoxEvidence {
    int cells = 0;     ///< in the footprint (inside the map)
    int observed = 0;  ///< free or occupied
    int refuted = 0;   ///< Refutes(.., max(box_clearance, margin))
    int occupied = 0;  ///< occupied by the ego's own returns
  };
  BoxEvidence Evaluate(const Box3d& box, int margin = 0) const;

  double sensor_height() const { return sensor_height_; }
  const FreeSpaceConfig& config() const { return config_; }

 private:
  int Index(double x, double y) const;  // -1 outside
  // Calls visit(x, y) for the centre of every cell of the map in the box's footprint (the
  // centre's cell when none is; nothing for a non-finite or huge box).
  template <typename Visit>
  void ForCells(const Box3d& box, Visit&& visit) const;
  void Cross(double x0, double y0, double z0, double x1, double y1, double z1);
  void MeasureClearance();

  FreeSpaceConfig config_;
  double sensor_height_;
  int side_;
  std::vector<std::uint8_t> occupied_;
  /// Chessboard distance in cells to the nearest occupied cell (255: that or more).
  std::vector<std::uint8_t> to_occupied_;
  std::vector<float> low_, high_;  ///< lowest and highest beam height (above the road) per cell
};

}  // namespace codiff::pipeline
