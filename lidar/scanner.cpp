#include "lidar/scanner.h"

#include <pmmintrin.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <xmmintrin.h>

#include <chrono>
#include <cmath>

#include "sim/error.h"
#include "sim/random.h"

namespace codiff::lidar {

namespace {

constexpr int kGrain = 16;  // columns per task: enough work per task, enough tasks per core

void FlushDenormalsToZero() {
  _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
  _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
}

double WeatherDefault(const std::string& weather, double clear, double rain, double fog) {
  return weather == "fog" ? fog : weather == "rain" ? rain : clear;
}

// The sensor's origin and heading when column `c` fires, and that time.
struct Firing {
  Eigen::Vector3f origin;
  float cos_yaw, sin_yaw;
  float time;        // s into the sweep
  float ray_time;    // Embree's [0, 1] motion time
};

Firing FiringOf(const ScanRequest& r, const SensorModel& s, bool distort, int c) {
  Firing f;
  f.time = static_cast<float>(c / (s.columns * s.rate));
  const double t = distort ? f.time : 0.0;
  const Eigen::Vector3d origin = r.pose.position + r.velocity * t;
  const double yaw = r.pose.yaw + r.yaw_rate * t;
  f.origin = origin.cast<float>();
  f.cos_yaw = static_cast<float>(std::cos(yaw));
  f.sin_yaw = static_cast<float>(std::sin(yaw));
  f.ray_time = distort ? static_cast<float>(t * s.rate) : 0.0f;
  return f;
}

void InitRay(RTCRayHit* rh, const Firing& f, float dx, float dy, float dz, float tnear,
             float tfar) {
  rh->ray.org_x = f.origin.x();
  rh->ray.org_y = f.origin.y();
  rh->ray.org_z = f.origin.z();
  // Sensor-frame direction turned by the sensor's yaw into the world frame.
  rh->ray.dir_x = f.cos_yaw * dx - f.sin_yaw * dy;
  rh->ray.dir_y = f.sin_yaw * dx + f.cos_yaw * dy;
  rh->ray.dir_z = dz;
  rh->ray.tnear = tnear;
  rh->ray.tfar = tfar;
  rh->ray.time = f.ray_time;
  rh->ray.mask = 0xFFFFFFFFu;
  rh->ray.id = 0;
  rh->ray.flags = 0;
  rh->hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh->hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
}

void CheckPose(const ScanRequest& r) {
  if (!r.pose.position.allFinite() || !std::isfinite(r.pose.yaw) || !r.velocity.allFinite() ||
      !std::isfinite(r.yaw_rate)) {
    throw Error("scan: the sensor pose or velocity is not finite");
  }
}

}  // namespace

Scanner::Scanner(SensorModel sensor, const sim::LidarPhysics& physics)
    : sensor_(std::move(sensor)), physics_(physics) {
  alpha_ = physics.attenuation >= 0 ? physics.attenuation
                                    : WeatherDefault(physics.weather, 0.0, 0.01, 0.06);
  backscatter_ = physics.backscatter >= 0 ? physics.backscatter
                                          : WeatherDefault(physics.weather, 0.0, 0.01, 0.2);
  if (physics.random_dropoff < 0 || physics.random_dropoff >= 1) {
    throw Error("lidar.physics.random_dropoff: expected a probability in [0, 1)");
  }
  min_power_ = sensor_.spec_reflectivity / (sensor_.max_range * sensor_.max_range);
  far_ = static_cast<float>(sensor_.max_range);
  for (const double e : sensor_.elevations_deg) {
    cos_elevation_.push_back(static_cast<float>(std::cos(e * M_PI / 180.0)));
    sin_elevation_.push_back(static_cast<float>(std::sin(e * M_PI / 180.0)));
  }
  for (int c = 0; c < sensor_.columns; ++c) {
    const double azimuth = -2.0 * M_PI * c / sensor_.columns;
    cos_azimuth_.push_back(static_cast<float>(std::cos(azimuth)));
    sin_azimuth_.push_back(static_cast<float>(std::sin(azimuth)));
  }
  slots_.resize(static_cast<std::size_t>(sensor_.columns) * sensor_.rings());
}

void Scanner::ScanColumns(Scene* scene, const ScanRequest& request, int begin, int end) {
  FlushDenormalsToZero();
  const int rings = sensor_.rings();
  const bool distort = physics_.motion_distortion;
  const float tnear = static_cast<float>(sensor_.min_range);
  const double two_alpha = 2.0 * alpha_;
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh;
  for (int c = begin; c < end; ++c) {
    sim::Rng rng(request.seed * 0x9e3779b97f4a7c15ULL + static_cast<std::uint64_t>(c));
    const Firing f = FiringOf(request, sensor_, distort, c);
    for (int r = 0; r < rings; ++r) {
      Slot& slot = slots_[static_cast<std::size_t>(c) * rings + r];
      slot.valid = false;
      const float dx = cos_elevation_[r] * cos_azimuth_[c];
      const float dy = cos_elevation_[r] * sin_azimuth_[c];
      const float dz = sin_elevation_[r];
      InitRay(&rh, f, dx, dy, dz, tnear, far_);
      rtcIntersect1(scene->handle(), &context, &rh);
      const bool hit = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
      double range = hit ? rh.ray.tfar : far_;
      float intensity = 0.0f;
      std::int32_t label = 0;
      bool detected = false;
      if (hit) {
        const Surface s = scene->SurfaceOf(rh.hit.instID[0], rh.hit.geomID, rh.hit.primID,
                                           {rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z});
        const float cos_incidence =
            std::fabs(s.normal.x() * rh.ray.dir_x + s.normal.y() * rh.ray.dir_y +
                      s.normal.z() * rh.ray.dir_z);
        const double echo = Reflectivity(s.material) * cos_incidence * std::exp(-two_alpha * range);
        if (physics_.intensity_dropoff) {
          // Detection probability x / (1 + x), x = P / P_min: 1/2 at the threshold.
          const double x = echo / (min_power_ * range * range);
          detected = rng.Uniform() * (1.0 + x) < x;
        } else {
          detected = true;
        }
        intensity = static_cast<float>(echo);
        label = s.label;
      }
      // Fog and rain: droplets near the sensor may return the beam before any surface does.
      if (backscatter_ > 0 && two_alpha > 0 && rng.Uniform() < backscatter_) {
        const double droplet = sensor_.min_range - std::log(1.0 - rng.Uniform()) / two_alpha;
        if (droplet < range) {
          range = droplet;
          intensity = static_cast<float>(0.02 + 0.03 * rng.Uniform());
          label = static_cast<std::int32_t>(SurfaceClass::kWeatherNoise);
          detected = true;
        }
      }
      if (!detected) continue;
      if (physics_.random_dropoff > 0 && rng.Uniform() < physics_.random_dropoff) continue;
      const float measured = static_cast<float>(range + sensor_.range_noise * rng.Gaussian());
      slot = {dx * measured, dy * measured, dz * measured, std::min(intensity, 1.0f), f.time, label,
              true};
    }
  }
}

PointCloud Scanner::Scan(Scene* scene, const ScanRequest& request, ScanStats* stats) {
  CheckPose(request);
  const auto start = std::chrono::steady_clock::now();
  scene->Hide(request.hide_uid);
  tbb::parallel_for(tbb::blocked_range<int>(0, sensor_.columns, kGrain),
                    [&](const tbb::blocked_range<int>& range) {
                      ScanColumns(scene, request, range.begin(), range.end());
                    });
  // Compact in (column, ring) order: the same bytes whatever the threads did.
  PointCloud cloud;
  cloud.sensor = sensor_.name;
  cloud.rings = sensor_.rings();
  cloud.columns = sensor_.columns;
  cloud.stamp = request.stamp;
  cloud.pose = request.pose;
  cloud.Reserve(slots_.size());
  const int rings = sensor_.rings();
  for (std::size_t i = 0; i < slots_.size(); ++i) {
    const Slot& s = slots_[i];
    if (!s.valid) continue;
    cloud.Add(s.x, s.y, s.z, s.intensity, static_cast<std::uint16_t>(i % rings), s.time, s.label);
  }
  if (stats != nullptr) {
    stats->rays = static_cast<std::int64_t>(slots_.size());
    stats->returns = static_cast<std::int64_t>(cloud.size());
    stats->milliseconds =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  }
  return cloud;
}

std::int64_t Scanner::IntersectOnly(Scene* scene, const ScanRequest& request) {
  CheckPose(request);
  scene->Hide(request.hide_uid);
  const int rings = sensor_.rings();
  const float tnear = static_cast<float>(sensor_.min_range);
  return tbb::parallel_reduce(
      tbb::blocked_range<int>(0, sensor_.columns, kGrain), std::int64_t{0},
      [&](const tbb::blocked_range<int>& range, std::int64_t hits) {
        FlushDenormalsToZero();
        RTCIntersectContext context;
        rtcInitIntersectContext(&context);
        RTCRayHit rh;
        for (int c = range.begin(); c < range.end(); ++c) {
          const Firing f = FiringOf(request, sensor_, physics_.motion_distortion, c);
          for (int r = 0; r < rings; ++r) {
            InitRay(&rh, f, cos_elevation_[r] * cos_azimuth_[c],
                    cos_elevation_[r] * sin_azimuth_[c], sin_elevation_[r], tnear, far_);
            rtcIntersect1(scene->handle(), &context, &rh);
            hits += rh.hit.geomID != RTC_INVALID_GEOMETRY_ID ? 1 : 0;
          }
        }
        return hits;
      },
      [](std::int64_t a, std::int64_t b) { return a + b; });
}

}  // namespace codiff::lidar
