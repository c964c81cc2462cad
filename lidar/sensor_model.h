#pragma once
// Spinning LiDAR models: the vertical beam table, columns per revolution, rotation rate, range
// limits and range noise, from the makers' published figures (Velodyne and Ouster data sheets).
//
// Sensor frame L: x forward, y left, z up. Ring r (0 = lowest beam) points at elevation
// elevations_deg[r]; column c fires at time c / (columns * rate) into the sweep, at azimuth
// -2π c / columns from the x axis (the head spins clockwise seen from above, as Velodyne and
// Ouster heads do).

#include <string>
#include <vector>

#include "sim/scenario.h"

namespace codiff::lidar {

struct SensorModel {
  std::string name;
  std::vector<double> elevations_deg;  ///< low -> high
  int columns = 0;                     ///< firings per revolution
  double rate = 10.0;                  ///< revolutions per second
  double min_range = 0.5;              ///< m
  double max_range = 120.0;            ///< m: nothing farther returns
  /// A Lambertian target of this reflectivity at normal incidence at max_range is detected with
  /// probability 1/2 (the detector's sensitivity; see scanner.h).
  double spec_reflectivity = 0.1;
  double range_noise = 0.02;  ///< m, 1 sigma, along the beam

  int rings() const { return static_cast<int>(elevations_deg.size()); }
  double sweep_duration() const { return 1.0 / rate; }
};

/// Names accepted by MakeSensor: vlp16, hdl32, hdl64, vls128, os1-64, os1-128, generic.
std::vector<std::string> SensorNames();

/// The model `config.model` with the config's overrides (columns, rate, range, noise) applied, or
/// a generic model built from the config's channels / FOV / elevation table.
/// @throws codiff::Error naming `field` (e.g. "lidar.vehicle") and the problem: an unknown name,
///         a malformed beam table (unsorted, out of ±90°, empty), zero columns, bad ranges.
SensorModel MakeSensor(const sim::SensorConfig& config, const std::string& field);

}  // namespace codiff::lidar
