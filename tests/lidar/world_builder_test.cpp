#include "lidar/world_builder.h"

#include <gtest/gtest.h>

#include <cmath>

#include "sim/base/error.h"

namespace codiff::lidar {
namespace {

// Two crossing two-lane roads with sidewalks, 400 m long: four blocks of free land.
sim::RoadGeometry Cross() {
  sim::RoadGeometry roads;
  auto lane = [&](const std::string& id, Eigen::Vector2d a, Eigen::Vector2d b, double w,
                  bool walk) {
    roads.lanes.push_back({id, {a, b}, w, walk});
  };
  lane("ew_0", {-200, -5.6}, {200, -5.6}, 2.0, true);
  lane("ew_1", {-200, -3.2}, {200, -3.2}, 3.2, false);
  lane("ew_2", {-200, 0.0}, {200, 0.0}, 3.2, false);
  lane("ns_0", {5.6, -200}, {5.6, 200}, 2.0, true);
  lane("ns_1", {3.2, -200}, {3.2, 200}, 3.2, false);
  lane("ns_2", {0.0, -200}, {0.0, 200}, 3.2, false);
  std::sort(roads.lanes.begin(), roads.lanes.end(), [](auto& a, auto& b) { return a.id < b.id; });
  roads.junctions.push_back({"c", {1.6, -1.6}, {{-8, -10}, {10, -10}, {10, 8}, {-8, 8}}});
  roads.min = {-200, -200};
  roads.max = {200, 200};
  return roads;
}

double DistanceToSegment(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                         const Eigen::Vector2d& b) {
  const Eigen::Vector2d d = b - a;
  const double t = std::clamp((p - a).dot(d) / d.squaredNorm(), 0.0, 1.0);
  return (p - (a + t * d)).norm();
}

TEST(WorldBuilder, BuildingsKeepTheirSetbackFromEveryLane) {
  const sim::RoadGeometry roads = Cross();
  sim::WorldConfig config;
  config.building_setback = 4.0;
  const TriangleMesh mesh = BuildStaticWorld(roads, config, 5);
  int buildings = 0;
  for (std::size_t t = 0; t < mesh.size(); ++t) {
    if (mesh.labels[t] != static_cast<std::int32_t>(SurfaceClass::kBuilding)) continue;
    ++buildings;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f v = mesh.vertices[mesh.triangles[t][k]];
      for (const sim::LaneGeometry& lane : roads.lanes) {
        const double clearance =
            DistanceToSegment(v.head<2>().cast<double>(), lane.centerline[0], lane.centerline[1]) -
            0.5 * lane.width;
        // The land mask has 1 m cells: allow one cell of rasterisation.
        ASSERT_GT(clearance, config.building_setback - 1.0) << lane.id;
      }
    }
  }
  EXPECT_GT(buildings, 100);  // the four blocks are built up
}

TEST(WorldBuilder, DeterministicPerSeedAndHasEveryLayer) {
  const sim::RoadGeometry roads = Cross();
  const TriangleMesh a = BuildStaticWorld(roads, {}, 1);
  const TriangleMesh b = BuildStaticWorld(roads, {}, 1);
  const TriangleMesh c = BuildStaticWorld(roads, {}, 2);
  EXPECT_EQ(a.vertices, b.vertices);
  EXPECT_NE(a.vertices, c.vertices);
  for (const SurfaceClass cls :
       {SurfaceClass::kRoad, SurfaceClass::kLaneMarking, SurfaceClass::kSidewalk,
        SurfaceClass::kTerrain, SurfaceClass::kBuilding, SurfaceClass::kPole,
        SurfaceClass::kVegetation, SurfaceClass::kSign}) {
    EXPECT_NE(std::count(a.labels.begin(), a.labels.end(), static_cast<std::int32_t>(cls)), 0)
        << LabelName(static_cast<std::int32_t>(cls));
  }
  // Sidewalks are raised to curb height.
  for (std::size_t t = 0; t < a.size(); ++t) {
    if (a.labels[t] != static_cast<std::int32_t>(SurfaceClass::kSidewalk)) continue;
    for (int k = 0; k < 3; ++k) {
      const float z = a.vertices[a.triangles[t][k]].z();
      ASSERT_TRUE(z == 0.0f || z == kSidewalkHeight) << z;
    }
  }
}

TEST(WorldBuilder, NoLanesIsAnError) {
  EXPECT_THROW(BuildStaticWorld(sim::RoadGeometry{}, {}, 1), Error);
}

TEST(OffsetPolyline, StraightAndBent) {
  const auto left = OffsetPolyline({{0, 0}, {10, 0}}, 2.0);
  EXPECT_TRUE(left[0].isApprox(Eigen::Vector2d(0, 2)));
  EXPECT_TRUE(left[1].isApprox(Eigen::Vector2d(10, 2)));
  const auto bent = OffsetPolyline({{0, 0}, {10, 0}, {10, 10}}, 1.0);
  EXPECT_TRUE(bent[1].isApprox(Eigen::Vector2d(10 - std::sqrt(0.5), std::sqrt(0.5))));
}

}  // namespace
}  // namespace codiff::lidar
