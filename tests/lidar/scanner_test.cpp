// Closed-form physics of the ray-cast LiDAR on hand-built scenes.
#include "lidar/scanner.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <numeric>

#include "lidar/pcd_io.h"
#include "lidar/scene.h"
#include "sim/base/error.h"

namespace codiff::lidar {
namespace {

constexpr double kDeg = M_PI / 180.0;

TriangleMesh Ground(Material material = Material::kAsphalt, float half = 400.0f) {
  TriangleMesh m;
  m.AddQuad({-half, -half, 0}, {half, -half, 0}, {half, half, 0}, {-half, half, 0}, material,
            static_cast<std::int32_t>(SurfaceClass::kRoad));
  return m;
}

// A wall facing -x at x = d (spanning y, z in ±half).
void AddWall(TriangleMesh* m, float d, float half = 200.0f) {
  m->AddQuad({d, -half, -half}, {d, half, -half}, {d, half, half}, {d, -half, half},
             Material::kConcrete, static_cast<std::int32_t>(SurfaceClass::kBuilding));
}

sim::LidarPhysics Ideal() {
  sim::LidarPhysics p;
  p.intensity_dropoff = false;  // every hit returns: counts follow from geometry alone
  return p;
}

SensorModel Hdl64(double noise = 0.02) {
  sim::SensorConfig c;
  c.model = "hdl64";
  c.range_noise = noise;
  return MakeSensor(c, "test");
}

ScanRequest At(double x, double y, double z, double yaw = 0.0) {
  ScanRequest r;
  r.pose.position = {x, y, z};
  r.pose.yaw = yaw;
  r.seed = 17;
  return r;
}

TEST(Scanner, FlatGroundSitsAtMinusHeightAndRingsAtTheirElevations) {
  Scene scene(Ground(), false);
  scene.Update({}, 0.1);
  const SensorModel sensor = Hdl64();
  Scanner scanner(sensor, Ideal());
  const double h = 1.9;
  const PointCloud cloud = scanner.Scan(&scene, At(3, -2, h, 0.7));
  ASSERT_GT(cloud.size(), 0u);
  const double sigma = sensor.range_noise;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    // Noise is along the beam, so the height error is at most sigma · |sin(elevation)| <= sigma.
    ASSERT_NEAR(cloud.z[i], -h, 3 * sigma) << i;
    // The direction is exact: the elevation is the table's.
    const double elevation = std::atan2(cloud.z[i], std::hypot(cloud.x[i], cloud.y[i])) / kDeg;
    ASSERT_NEAR(elevation, sensor.elevations_deg[cloud.ring[i]], 1e-3) << i;
    ASSERT_EQ(cloud.label[i], static_cast<std::int32_t>(SurfaceClass::kRoad));
  }
  // Only the downward beams hit the ground, each in every column (nothing else in the world),
  // and only while the ground is within max_range.
  int downward = 0;
  for (const double e : sensor.elevations_deg) {
    if (e < 0 && h / std::sin(-e * kDeg) < sensor.max_range) ++downward;
  }
  EXPECT_EQ(cloud.size(), static_cast<std::size_t>(downward) * sensor.columns);
}

TEST(Scanner, WallAtTenMetresReturnsTenMetresWithTheSensorsNoise) {
  TriangleMesh mesh;
  AddWall(&mesh, 10.0f);
  Scene scene(mesh, false);
  scene.Update({}, 0.1);
  const SensorModel sensor = Hdl64(0.02);
  Scanner scanner(sensor, Ideal());
  const PointCloud cloud = scanner.Scan(&scene, At(0, 0, 0));
  // The beam at azimuth 0 and elevation e meets the wall at range 10 / cos(e); the residual
  // along x is noise · cos(e) cos(azimuth): its spread is close to sigma for near-normal beams.
  double sum = 0, sum2 = 0, worst = 0;
  int n = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const double azimuth = std::atan2(cloud.y[i], cloud.x[i]);
    if (std::fabs(azimuth) > 5 * kDeg) continue;
    const double range =
        std::sqrt(cloud.x[i] * cloud.x[i] + cloud.y[i] * cloud.y[i] + cloud.z[i] * cloud.z[i]);
    const double dir_x = cloud.x[i] / range;
    const double expected_range = 10.0 / dir_x;
    const double residual = range - expected_range;
    sum += residual;
    sum2 += residual * residual;
    worst = std::max(worst, std::fabs(residual));
    ++n;
  }
  ASSERT_GT(n, 1000);
  const double mean = sum / n;
  const double sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 4 * sensor.range_noise / std::sqrt(n));  // unbiased
  EXPECT_NEAR(sd, sensor.range_noise, 0.1 * sensor.range_noise);  // sd of n draws: ~1/sqrt(2n)
  EXPECT_LT(worst, 6 * sensor.range_noise);
}

TEST(Scanner, EveryBeamOfAClosedRoomReturnsOncePerColumnAndRing) {
  TriangleMesh room;
  room.AddBox({-30, -30, -5}, {30, 30, 20}, Material::kConcrete,
              static_cast<std::int32_t>(SurfaceClass::kBuilding));
  Scene scene(room, false);
  scene.Update({}, 0.1);
  sim::SensorConfig c;
  c.model = "vlp16";
  Scanner scanner(MakeSensor(c, "test"), Ideal());
  ScanStats stats;
  const PointCloud cloud = scanner.Scan(&scene, At(1, 2, 1.5), &stats);
  EXPECT_EQ(cloud.size(), 16u * 1800u);
  EXPECT_EQ(stats.rays, 16 * 1800);
  EXPECT_DOUBLE_EQ(stats.hit_fraction(), 1.0);
  std::map<int, int> per_ring;
  for (const auto r : cloud.ring) ++per_ring[r];
  ASSERT_EQ(per_ring.size(), 16u);
  for (const auto& [ring, count] : per_ring) EXPECT_EQ(count, 1800) << ring;
  // Time offsets span one revolution: column c fires at c / (columns · rate).
  EXPECT_FLOAT_EQ(*std::max_element(cloud.time.begin(), cloud.time.end()),
                  static_cast<float>(1799.0 / (1800 * 10.0)));
}

sim::Actor Car(int uid, double x, double y, double yaw,
               sim::ActorClass cls = sim::ActorClass::kCar) {
  sim::Actor a;
  a.id = "v" + std::to_string(uid);
  a.uid = uid;
  a.cls = cls;
  a.size =
      cls == sim::ActorClass::kBus ? Eigen::Vector3d(12, 2.5, 3.4) : Eigen::Vector3d(5, 1.8, 1.5);
  a.center = {x, y, a.size.z() / 2};
  a.yaw = yaw;
  return a;
}

bool InsideBox(const Eigen::Vector3d& p, const sim::Actor& a, double margin) {
  const Eigen::Vector3d local =
      Eigen::AngleAxisd(-a.yaw, Eigen::Vector3d::UnitZ()) * (p - a.center);
  return (local.cwiseAbs() - 0.5 * a.size).maxCoeff() <= margin;
}

TEST(Scanner, PointsLabelledWithAnActorLieInsideItsBoxAndTheSensorNeverSeesItself) {
  Scene scene(Ground(), false);
  sim::WorldState world;
  world.actors = {Car(0, 0, 0, 0.3), Car(1, 8, 3, 1.2), Car(2, -6, -4, -2.0),
                  Car(3, 15, -6, 0.0, sim::ActorClass::kBus), Car(4, -3, 9, 2.6)};
  scene.Update(world, 0.1);
  const SensorModel sensor = Hdl64();
  Scanner scanner(sensor, Ideal());
  ScanRequest request = At(0, 0, 1.9);  // on the roof of actor 0
  request.pose.yaw = 0.3;
  request.hide_uid = 0;
  const PointCloud cloud = scanner.Scan(&scene, request);
  const Eigen::Isometry3d X_W_L = request.pose.ToIsometry();
  std::map<int, int> hits;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const int label = cloud.label[i];
    if (label < 0) continue;
    ++hits[label];
    const Eigen::Vector3d p = X_W_L * Eigen::Vector3d(cloud.x[i], cloud.y[i], cloud.z[i]);
    ASSERT_TRUE(InsideBox(p, world.actors[label], 6 * sensor.range_noise))
        << label << " " << p.transpose();
  }
  EXPECT_EQ(hits.count(0), 0u) << "the sensor saw its own vehicle";
  for (int uid = 1; uid <= 4; ++uid) EXPECT_GT(hits[uid], 50) << uid;
  // The same sweep without hiding the carrier does hit it: the check above can fail.
  request.hide_uid = -1;
  const PointCloud unhidden = scanner.Scan(&scene, request);
  EXPECT_GT(std::count(unhidden.label.begin(), unhidden.label.end(), 0), 100);
}

TEST(Scanner, ACarrierHiddenForItsOwnScanIsSeenByEveryoneOnTheNextTick) {
  // The agents scan in turn, each hiding its own carrier; the last one's must not stay hidden
  // into the next tick (it once did: that agent's vehicle was invisible to all the others).
  Scene scene(Ground(), false);
  sim::WorldState world;
  world.actors = {Car(0, 0, 0, 0.0), Car(1, 10, 0, 0.0)};
  scene.Update(world, 0.1);
  Scanner scanner(Hdl64(), Ideal());
  ScanRequest at_0 = At(0, 0, 1.9), at_1 = At(10, 0, 1.9);
  at_0.hide_uid = 0, at_1.hide_uid = 1;
  auto hits_on = [](const PointCloud& cloud, int uid) {
    return std::count(cloud.label.begin(), cloud.label.end(), uid);
  };
  EXPECT_GT(hits_on(scanner.Scan(&scene, at_0), 1), 100);
  EXPECT_GT(hits_on(scanner.Scan(&scene, at_1), 0), 100);  // agent 1 scans last, hiding car 1
  world.actors[0].center.x() += 1.0, world.actors[1].center.x() += 1.0;
  scene.Update(world, 0.1);
  at_0.pose.position.x() += 1.0;
  EXPECT_GT(hits_on(scanner.Scan(&scene, at_0), 1), 100) << "car 1 stayed hidden";
}

TEST(Scanner, MotionDistortionDisplacesAStaticWallByVelocityTimesTimeOffset) {
  TriangleMesh mesh;
  AddWall(&mesh, 30.0f);
  Scene scene(mesh, true);
  scene.Update({}, 0.1);
  sim::LidarPhysics physics = Ideal();
  physics.motion_distortion = true;
  const SensorModel sensor = Hdl64(0.0);  // noise-free: the displacement alone
  Scanner distorted(sensor, physics);
  ScanRequest request = At(0, 0, 0);
  request.velocity = {20.0, 0.0, 0.0};  // 72 km/h toward the wall
  const PointCloud cloud = distorted.Scan(&scene, request);
  ASSERT_GT(cloud.size(), 1000u);
  float largest_shift = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    // In the sensor frame at firing time the wall is at 30 - v t.
    ASSERT_NEAR(cloud.x[i], 30.0 - 20.0 * cloud.time[i], 2e-3) << i;
    largest_shift = std::max(largest_shift, 20.0f * cloud.time[i]);
  }
  EXPECT_GT(largest_shift, 0.9f);  // the wall is seen during the first and last quarter turn
  physics.motion_distortion = false;
  Scanner frozen(sensor, physics);
  for (const float x : frozen.Scan(&scene, request).x) ASSERT_NEAR(x, 30.0f, 2e-3);
}

TEST(Scanner, IntensityFollowsReflectivityIncidenceAndFog) {
  TriangleMesh mesh;
  AddWall(&mesh, 10.0f);
  Scene scene(mesh, false);
  scene.Update({}, 0.1);
  const float rho = Reflectivity(Material::kConcrete);
  sim::LidarPhysics clear = Ideal();
  sim::LidarPhysics fog = Ideal();
  fog.weather = "fog";
  fog.backscatter = 0.0;  // attenuation alone
  const SensorModel sensor = Hdl64(0.0);
  const PointCloud a = Scanner(sensor, clear).Scan(&scene, At(0, 0, 0));
  const PointCloud b = Scanner(sensor, fog).Scan(&scene, At(0, 0, 0));
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double range = std::sqrt(a.x[i] * a.x[i] + a.y[i] * a.y[i] + a.z[i] * a.z[i]);
    const double cos_incidence = a.x[i] / range;  // the wall's normal is x
    ASSERT_NEAR(a.intensity[i], rho * cos_incidence, 1e-5);
    ASSERT_NEAR(b.intensity[i], rho * cos_incidence * std::exp(-2 * 0.06 * range), 1e-5);
  }
}

TEST(Scanner, SameSeedSameBytesOtherSeedOtherNoise) {
  Scene scene(Ground(), false);
  sim::WorldState world;
  world.actors = {Car(0, 10, 0, 0), Car(1, -8, 4, 1)};
  scene.Update(world, 0.1);
  sim::LidarPhysics physics;  // with probabilistic drop-off
  physics.random_dropoff = 0.1;
  Scanner scanner(Hdl64(), physics);
  const std::string a = EncodePcd(scanner.Scan(&scene, At(0, 0, 1.9)));
  const std::string b = EncodePcd(scanner.Scan(&scene, At(0, 0, 1.9)));
  ScanRequest other = At(0, 0, 1.9);
  other.seed = 18;
  const std::string c = EncodePcd(scanner.Scan(&scene, other));
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(Scanner, FogAddsDropletReturnsNearTheSensor) {
  Scene scene(Ground(), false);
  scene.Update({}, 0.1);
  sim::LidarPhysics fog;
  fog.weather = "fog";
  const PointCloud cloud = Scanner(Hdl64(), fog).Scan(&scene, At(0, 0, 1.9));
  const auto noise = std::count(cloud.label.begin(), cloud.label.end(),
                                static_cast<std::int32_t>(SurfaceClass::kWeatherNoise));
  EXPECT_GT(noise, 0);
  double mean_range = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (cloud.label[i] != static_cast<std::int32_t>(SurfaceClass::kWeatherNoise)) continue;
    mean_range +=
        std::sqrt(cloud.x[i] * cloud.x[i] + cloud.y[i] * cloud.y[i] + cloud.z[i] * cloud.z[i]);
  }
  // Droplet ranges follow min_range + Exp(2 alpha), truncated by the ground: mean < 1/(2 alpha).
  EXPECT_LT(mean_range / noise, 0.5 + 1.0 / (2 * 0.06));
}

TEST(Scanner, RejectsNonFinitePosesAndEmptyScenes) {
  Scene scene(Ground(), false);
  scene.Update({}, 0.1);
  Scanner scanner(Hdl64(), Ideal());
  ScanRequest bad = At(0, 0, 1.9);
  bad.pose.position.x() = std::nan("");
  EXPECT_THROW(scanner.Scan(&scene, bad), Error);
  bad = At(0, 0, 1.9);
  bad.pose.yaw = INFINITY;
  EXPECT_THROW(scanner.Scan(&scene, bad), Error);
  try {
    Scene empty(TriangleMesh{}, false);
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "the LiDAR scene has no geometry");
  }
}

}  // namespace
}  // namespace codiff::lidar

namespace codiff::lidar {
namespace {

TEST(Scanner, PacketWidthDoesNotChangeTheSweep) {
  Scene scene(Ground(), false);
  sim::WorldState world;
  world.actors = {Car(0, 10, 0, 0), Car(1, -8, 4, 1), Car(2, 3, -7, 2, sim::ActorClass::kBus)};
  scene.Update(world, 0.1);
  Scanner scanner(Hdl64(), sim::LidarPhysics{});
  scanner.set_packet_width(1);
  const PointCloud reference = scanner.Scan(&scene, At(0, 0, 1.9));
  for (const int width : {4, 8, 16}) {
    scanner.set_packet_width(width);
    const PointCloud cloud = scanner.Scan(&scene, At(0, 0, 1.9));
    ASSERT_EQ(cloud.size(), reference.size()) << width;
    EXPECT_EQ(cloud.label, reference.label) << width;
    EXPECT_EQ(cloud.ring, reference.ring) << width;
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      // Packet and single-ray traversals may round the hit distance differently in the last bits.
      ASSERT_NEAR(cloud.x[i], reference.x[i], 1e-4) << width << " " << i;
      ASSERT_NEAR(cloud.z[i], reference.z[i], 1e-4) << width << " " << i;
    }
  }
  EXPECT_THROW(scanner.set_packet_width(3), Error);
}

}  // namespace
}  // namespace codiff::lidar
