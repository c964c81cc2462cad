#pragma once
// One LiDAR sweep of one agent: points in the sensor frame L (x forward, y left, z up, metres) at
// the moment each point's column fired, with intensity, ring, time offset and ground-truth label.
// Structure of arrays: every vector has size() entries.

#include <cstdint>
#include <string>
#include <vector>

#include "sim/world_state.h"

namespace codiff::lidar {

struct PointCloud {
  std::vector<float> x, y, z;
  std::vector<float> intensity;     ///< [0, 1]: reflectivity · cos(incidence) · atmospheric loss
  std::vector<std::uint16_t> ring;  ///< 0 = lowest beam
  std::vector<float> time;          ///< s since the start of the sweep
  std::vector<std::int32_t> label;  ///< actor uid (>= 0) or lidar::SurfaceClass (< 0)

  std::string sensor;    ///< model name
  int rings = 0;         ///< beams of the sensor
  int columns = 0;       ///< firings per revolution
  double stamp = 0.0;    ///< s, simulation time of the sweep start
  sim::PlanarPose pose;  ///< X_W_L at the sweep start (true pose)

  std::size_t size() const { return x.size(); }
  void Reserve(std::size_t n);
  void Clear();
  void Add(float px, float py, float pz, float i, std::uint16_t r, float t, std::int32_t l);
};

}  // namespace codiff::lidar
