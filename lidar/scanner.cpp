#include "lidar/scanner.h"

#include <pmmintrin.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <xmmintrin.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <type_traits>

#include "lidar/scene.h"
#include "sim/base/error.h"
#include "sim/base/random.h"

namespace codiff::lidar {

namespace {

constexpr int kChunkColumns = 16;  // columns per task: enough work per task, enough tasks per core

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
  float cos_yaw = 1.0f, sin_yaw = 0.0f;
  float time = 0.0f;      // s into the sweep
  float ray_time = 0.0f;  // Embree's [0, 1] motion time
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

// One beam's intersection, whichever kernel width produced it.
struct BeamHit {
  float range;  // tfar: the hit distance, or far_ when nothing was hit
  unsigned inst, geom, prim;
  float ng_x, ng_y, ng_z;     // Embree's geometric normal (object space of the instance)
  float dir_x, dir_y, dir_z;  // world direction
};

// The world directions of one column's beams: ring r's sensor-frame direction (elevation from
// `cos_e`, `sin_e`, the column's azimuth from `cos_a`, `sin_a`) turned by the sensor's yaw. Held
// and passed by value, so that the compiler sees that the rays written do not alias it.
struct ColumnBeams {
  Firing f;
  const float* cos_e;
  const float* sin_e;
  float cos_a, sin_a;

  void Direction(int r, float* x, float* y, float* z) const {
    const float dx = cos_e[r] * cos_a, dy = cos_e[r] * sin_a;
    *x = f.cos_yaw * dx - f.sin_yaw * dy;
    *y = f.sin_yaw * dx + f.cos_yaw * dy;
    *z = sin_e[r];
  }
};

// Casts a column's beams one rtcIntersect1 call each.
inline void CastSingleRays(RTCScene scene, RTCIntersectContext* context, ColumnBeams beams,
                           int rings, float tnear, float tfar, BeamHit* out) {
  const Firing& f = beams.f;
  RTCRayHit rh;  // NOLINT(cppcoreguidelines-pro-type-member-init): every field Embree reads is
                 // set per ray
  for (int r = 0; r < rings; ++r) {
    rh.ray.org_x = f.origin.x();
    rh.ray.org_y = f.origin.y();
    rh.ray.org_z = f.origin.z();
    beams.Direction(r, &rh.ray.dir_x, &rh.ray.dir_y, &rh.ray.dir_z);
    rh.ray.tnear = tnear;
    rh.ray.tfar = tfar;
    rh.ray.time = f.ray_time;
    rh.ray.mask = 0xFFFFFFFFu;
    rh.ray.id = 0;
    rh.ray.flags = 0;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    rtcIntersect1(scene, context, &rh);
    out[r] = {rh.ray.tfar, rh.hit.instID[0], rh.hit.geomID, rh.hit.primID, rh.hit.Ng_x,
              rh.hit.Ng_y, rh.hit.Ng_z,      rh.ray.dir_x,  rh.ray.dir_y,  rh.ray.dir_z};
  }
}

// Casts the beams of one column, rings [0, rings), `W` rays per Embree call (1, 4, 8 or 16):
// the same rays whatever W is.
template <int W>
void CastColumn(RTCScene scene, RTCIntersectContext* context, const Firing& f, const float* cos_e,
                const float* sin_e, float cos_a, float sin_a, int rings, float tnear, float tfar,
                BeamHit* out) {
  const ColumnBeams beams{f, cos_e, sin_e, cos_a, sin_a};
  if constexpr (W == 1) {
    CastSingleRays(scene, context, beams, rings, tnear, tfar, out);
  } else {
    using Packet =
        std::conditional_t<W == 4, RTCRayHit4, std::conditional_t<W == 8, RTCRayHit8, RTCRayHit16>>;
    alignas(64) Packet p;
    alignas(64) int valid[W];
    for (int base = 0; base < rings; base += W) {
      for (int i = 0; i < W; ++i) {
        const int r = base + i;
        valid[i] = r < rings ? -1 : 0;
        p.ray.org_x[i] = f.origin.x();
        p.ray.org_y[i] = f.origin.y();
        p.ray.org_z[i] = f.origin.z();
        beams.Direction(r < rings ? r : rings - 1, &p.ray.dir_x[i], &p.ray.dir_y[i],
                        &p.ray.dir_z[i]);
        p.ray.tnear[i] = tnear;
        p.ray.tfar[i] = tfar;
        p.ray.time[i] = f.ray_time;
        p.ray.mask[i] = 0xFFFFFFFFu;
        p.ray.id[i] = 0;
        p.ray.flags[i] = 0;
        p.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
        p.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
      }
      if constexpr (W == 4) rtcIntersect4(valid, scene, context, &p);
      if constexpr (W == 8) rtcIntersect8(valid, scene, context, &p);
      if constexpr (W == 16) rtcIntersect16(valid, scene, context, &p);
      for (int i = 0; i < W && base + i < rings; ++i) {
        out[base + i] = {p.ray.tfar[i],  p.hit.instID[0][i], p.hit.geomID[i], p.hit.primID[i],
                         p.hit.Ng_x[i],  p.hit.Ng_y[i],      p.hit.Ng_z[i],   p.ray.dir_x[i],
                         p.ray.dir_y[i], p.ray.dir_z[i]};
      }
    }
  }
}

using CastFn = void (*)(RTCScene, RTCIntersectContext*, const Firing&, const float*, const float*,
                        float, float, int, float, float, BeamHit*);

CastFn Kernel(int width) {
  switch (width) {
    case 4:
      return CastColumn<4>;
    case 8:
      return CastColumn<8>;
    case 16:
      return CastColumn<16>;
    default:
      return CastColumn<1>;
  }
}

constexpr int kMaxRings = 512;

void CheckPose(const ScanRequest& r) {
  if (!r.pose.position.allFinite() || !std::isfinite(r.pose.yaw) || !r.velocity.allFinite() ||
      !std::isfinite(r.yaw_rate)) {
    throw Error("scan: the sensor pose or velocity is not finite");
  }
}

// The scanner's physics as a beam's return needs it.
struct EchoModel {
  double two_alpha = 0.0;    // attenuation there and back, 1/m
  double min_power = 0.0;    // P_min: detected with probability 1/2
  double backscatter = 0.0;  // probability per beam of a droplet's return
  double min_range = 0.0;    // m
  bool intensity_dropoff = false;
};

// What one beam returned: range, intensity, label, and whether the sensor detected it.
struct BeamReturn {
  double range = 0.0;
  float intensity = 0.0f;
  std::int32_t label = 0;
  bool detected = false;
};

// The echo of a beam off the surface it hit; with intensity drop-off, detected with probability
// x / (1 + x), x = P / P_min (1/2 at the threshold), one draw of `rng`.
inline void SurfaceEcho(Scene* scene, const BeamHit& h, const EchoModel& m, Rng* rng,
                        BeamReturn* b) {
  const Surface s = scene->SurfaceOf(h.inst, h.prim, {h.ng_x, h.ng_y, h.ng_z});
  const float cos_incidence =
      std::fabs(s.normal.x() * h.dir_x + s.normal.y() * h.dir_y + s.normal.z() * h.dir_z);
  const double transmission = m.two_alpha > 0 ? std::exp(-m.two_alpha * b->range) : 1.0;
  const double echo = Reflectivity(s.material) * cos_incidence * transmission;
  if (m.intensity_dropoff) {
    const double x = echo / (m.min_power * b->range * b->range);
    b->detected = rng->Uniform() * (1.0 + x) < x;
  } else {
    b->detected = true;
  }
  b->intensity = static_cast<float>(echo);
  b->label = s.label;
}

// What beam `h` returned: its surface's echo, unless a droplet near the sensor (fog and rain)
// returned it first.
inline BeamReturn ReturnOf(Scene* scene, const BeamHit& h, const EchoModel& m, Rng* rng) {
  BeamReturn b;
  b.range = h.range;
  if (h.geom != RTC_INVALID_GEOMETRY_ID) SurfaceEcho(scene, h, m, rng, &b);
  if (m.backscatter > 0 && m.two_alpha > 0 && rng->Uniform() < m.backscatter) {
    const double droplet = m.min_range - std::log(1.0 - rng->Uniform()) / m.two_alpha;
    if (droplet < b.range) {
      b.range = droplet;
      b.intensity = static_cast<float>(0.02 + 0.03 * rng->Uniform());
      b.label = static_cast<std::int32_t>(SurfaceClass::kWeatherNoise);
      b.detected = true;
    }
  }
  return b;
}
}  // namespace

Scanner::Scanner(SensorModel sensor, const sim::LidarPhysics& physics)
    : sensor_(std::move(sensor)),
      physics_(physics),
      alpha_(physics.attenuation >= 0 ? physics.attenuation
                                      : WeatherDefault(physics.weather, 0.0, 0.01, 0.06)),
      backscatter_(physics.backscatter >= 0 ? physics.backscatter
                                            : WeatherDefault(physics.weather, 0.0, 0.01, 0.2)) {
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
  if (sensor_.rings() > kMaxRings) throw MakeError("lidar: at most ", kMaxRings, " rings");
  chunks_ = (sensor_.columns + kChunkColumns - 1) / kChunkColumns;
  const std::size_t capacity = static_cast<std::size_t>(sensor_.columns) * sensor_.rings();
  for (auto* v : {&buffer_.x, &buffer_.y, &buffer_.z, &buffer_.intensity, &buffer_.time}) {
    v->resize(capacity);
  }
  buffer_.ring.resize(capacity);
  buffer_.label.resize(capacity);
  returns_.resize(chunks_);
}

void Scanner::set_packet_width(int width) {
  if (width != 1 && width != 4 && width != 8 && width != 16) {
    throw MakeError("lidar packet width must be 1, 4, 8 or 16, got ", width);
  }
  packet_width_ = width;
}

std::uint32_t Scanner::ScanChunk(Scene* scene, const ScanRequest& request, int chunk) {
  FlushDenormalsToZero();
  const int begin = chunk * kChunkColumns;
  const int end = std::min(begin + kChunkColumns, sensor_.columns);
  const int rings = sensor_.rings();
  const bool distort = physics_.motion_distortion;
  const float tnear = static_cast<float>(sensor_.min_range);
  const EchoModel echo{2.0 * alpha_, min_power_, backscatter_, sensor_.min_range,
                       physics_.intensity_dropoff};
  const CastFn cast = Kernel(packet_width_);
  RTCIntersectContext context;  // NOLINT(cppcoreguidelines-pro-type-member-init): set by the call
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  BeamHit hits[kMaxRings];
  const std::size_t first = static_cast<std::size_t>(begin) * rings;
  std::size_t out = first;
  for (int c = begin; c < end; ++c) {
    Rng rng(request.seed * 0x9e3779b97f4a7c15ULL + static_cast<std::uint64_t>(c));
    const Firing f = FiringOf(request, sensor_, distort, c);
    cast(scene->handle(), &context, f, cos_elevation_.data(), sin_elevation_.data(),
         cos_azimuth_[c], sin_azimuth_[c], rings, tnear, far_, hits);
    for (int r = 0; r < rings; ++r) {
      const BeamReturn b = ReturnOf(scene, hits[r], echo, &rng);
      if (!b.detected) continue;
      if (physics_.random_dropoff > 0 && rng.Uniform() < physics_.random_dropoff) continue;
      // The point in the sensor frame at firing time: the beam's own direction times the range.
      const float measured = static_cast<float>(b.range) +
                             static_cast<float>(sensor_.range_noise) * rng.GaussianFloat();
      const float ce = cos_elevation_[r];
      buffer_.x[out] = ce * cos_azimuth_[c] * measured;
      buffer_.y[out] = ce * sin_azimuth_[c] * measured;
      buffer_.z[out] = sin_elevation_[r] * measured;
      buffer_.intensity[out] = std::min(b.intensity, 1.0f);
      buffer_.time[out] = f.time;
      buffer_.ring[out] = static_cast<std::uint16_t>(r);
      buffer_.label[out] = b.label;
      ++out;
    }
  }
  return static_cast<std::uint32_t>(out - first);
}

void Scanner::Gather(PointCloud* cloud) {
  // Chunks in order, each a block copy: the output is in (column, ring) order whatever the
  // threads did, so its bytes do not depend on scheduling.
  std::vector<std::size_t> offset(chunks_ + 1, 0);
  for (int k = 0; k < chunks_; ++k) offset[k + 1] = offset[k] + returns_[k];
  const std::size_t total = offset[chunks_];
  for (auto* v : {&cloud->x, &cloud->y, &cloud->z, &cloud->intensity, &cloud->time})
    v->resize(total);
  cloud->ring.resize(total);
  cloud->label.resize(total);
  const int rings = sensor_.rings();
  tbb::parallel_for(0, chunks_, [&](int k) {
    const std::size_t from = static_cast<std::size_t>(k) * kChunkColumns * rings;
    const std::size_t n = returns_[k];
    auto copy = [&](const auto& source, auto& target) {
      std::copy_n(source.begin() + from, n, target.begin() + offset[k]);
    };
    copy(buffer_.x, cloud->x);
    copy(buffer_.y, cloud->y);
    copy(buffer_.z, cloud->z);
    copy(buffer_.intensity, cloud->intensity);
    copy(buffer_.time, cloud->time);
    copy(buffer_.ring, cloud->ring);
    copy(buffer_.label, cloud->label);
  });
}

PointCloud Scanner::Scan(Scene* scene, const ScanRequest& request, ScanStats* stats) {
  CheckPose(request);
  const auto start = std::chrono::steady_clock::now();
  scene->Hide(request.hide_uid);
  tbb::parallel_for(0, chunks_, [&](int k) { returns_[k] = ScanChunk(scene, request, k); });
  PointCloud cloud;
  cloud.sensor = sensor_.name;
  cloud.rings = sensor_.rings();
  cloud.columns = sensor_.columns;
  cloud.stamp = request.stamp;
  cloud.pose = request.pose;
  Gather(&cloud);
  if (stats != nullptr) {
    stats->rays = static_cast<std::int64_t>(sensor_.columns) * sensor_.rings();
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
  const CastFn cast = Kernel(packet_width_);
  return tbb::parallel_reduce(
      tbb::blocked_range<int>(0, sensor_.columns, kChunkColumns), std::int64_t{0},
      [&](const tbb::blocked_range<int>& range, std::int64_t hits) {
        FlushDenormalsToZero();
        RTCIntersectContext context;  // NOLINT(cppcoreguidelines-pro-type-member-init): set next
        rtcInitIntersectContext(&context);
        context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        BeamHit beams[kMaxRings];
        for (int c = range.begin(); c < range.end(); ++c) {
          const Firing f = FiringOf(request, sensor_, physics_.motion_distortion, c);
          cast(scene->handle(), &context, f, cos_elevation_.data(), sin_elevation_.data(),
               cos_azimuth_[c], sin_azimuth_[c], rings, tnear, far_, beams);
          for (int r = 0; r < rings; ++r) hits += beams[r].geom != RTC_INVALID_GEOMETRY_ID ? 1 : 0;
        }
        return hits;
      },
      [](std::int64_t a, std::int64_t b) { return a + b; });
}

}  // namespace codiff::lidar
