#pragma once
// Casting one sensor's sweep into a Scene and turning hits into LiDAR returns.
//
// Per beam (ring r, column c): fired at t = c / (columns · rate) into the sweep from the sensor
// pose at t (with motion distortion: the start pose moved by the sensor's velocity and yaw rate;
// without it the world is frozen at the sweep start, as in CARLA). A hit at range R on a surface
// of reflectivity rho at incidence theta returns power P ∝ rho cos(theta) exp(-2 alpha R) / R²
// (laser radar equation, atmospheric extinction alpha from the weather). It is detected with
// probability x / (1 + x), x = P / P_min, where P_min is the echo of the sensor's spec target
// (spec_reflectivity at normal incidence at max_range) — a detector whose chance rises with the
// signal, so that dark, grazing or distant surfaces thin out the way they do in real scans — and
// if it survives the random drop-off; nothing beyond max_range returns; its range is blurred by
// N(0, range_noise²); its intensity is the range-compensated rho cos(theta) exp(-2 alpha R) in [0,
// 1]. In fog or rain a beam may instead return from droplets at a range drawn from Exp(2 alpha)
// (backscatter, labelled weather_noise).
//
// Deterministic: each column draws from its own RNG stream seeded by (seed, column), so the output
// does not depend on the number of threads.

#include <cstdint>
#include <vector>

#include "lidar/point_cloud.h"
#include "lidar/sensor_model.h"
#include "sim/scenario.h"

namespace codiff::lidar {

struct ScanRequest {
  sim::PlanarPose pose;                                ///< X_W_L at the sweep start
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();  ///< m/s in W (motion distortion)
  double yaw_rate = 0.0;                               ///< rad/s (motion distortion)
  double stamp = 0.0;                                  ///< s, simulation time of the sweep start
  int hide_uid = -1;       ///< the actor carrying the sensor: never hit by its own beams
  std::uint64_t seed = 0;  ///< noise and drop-off stream
};

struct ScanStats {
  std::int64_t rays = 0;
  std::int64_t returns = 0;
  double milliseconds = 0.0;
  double hit_fraction() const { return rays == 0 ? 0.0 : static_cast<double>(returns) / rays; }
};

class Scene;  // lidar/scene.h: Embree, internal to lidar/

class Scanner {
 public:
  /// @throws codiff::Error on an invalid physics config.
  Scanner(SensorModel sensor, const sim::LidarPhysics& physics);

  /// Casts one sweep. `scene` must have been Update()d for this tick.
  /// @throws codiff::Error if the pose is not finite.
  PointCloud Scan(Scene* scene, const ScanRequest& request, ScanStats* stats = nullptr);

  /// The bare Embree kernel on exactly the rays of Scan (same directions, same ranges, same packet
  /// width) and a hit count, nothing else. The baseline of the LiDAR benchmark.
  std::int64_t IntersectOnly(Scene* scene, const ScanRequest& request);

  /// Rays per Embree call: 1 (rtcIntersect1) or 4, 8, 16 (packets of one column's rings).
  /// The output does not depend on it.
  void set_packet_width(int width);
  int packet_width() const { return packet_width_; }

  const SensorModel& sensor() const { return sensor_; }
  double attenuation() const { return alpha_; }
  double backscatter() const { return backscatter_; }

 private:
  /// Casts the columns of one chunk and writes its returns, packed, at the chunk's own region of
  /// buffer_; returns how many there were.
  std::uint32_t ScanChunk(Scene* scene, const ScanRequest& request, int chunk);
  void Gather(PointCloud* cloud);

  SensorModel sensor_;
  sim::LidarPhysics physics_;
  int packet_width_ = 16;     // fastest here (build/bench/lidar_bench)
  double alpha_ = 0.0;        ///< 1/m
  double backscatter_ = 0.0;  ///< probability per beam
  double min_power_ = 0.0;    ///< P_min: detected with probability 1/2
  float far_ = 0.0f;          ///< max_range
  std::vector<float> cos_elevation_, sin_elevation_;
  std::vector<float> cos_azimuth_, sin_azimuth_;
  int chunks_ = 0;                      ///< column chunks of kChunkColumns, the unit of parallelism
  PointCloud buffer_;                   ///< chunk c's returns start at c · kChunkColumns · rings
  std::vector<std::uint32_t> returns_;  ///< per chunk
};

}  // namespace codiff::lidar
