#pragma once
// The static LiDAR world around a SUMO road network, as one triangle mesh:
//   terrain   a ground plane under everything (z = -2 cm, so that roads win),
//   roads     every lane as an asphalt strip at z = 0, junction areas, dashed lane markings,
//   sidewalks raised 15 cm with vertical curbs,
//   buildings extruded footprints in the free land between roads (lots placed from the seed,
//             kept building_setback away from every lane; the network's "building" polygons too),
//   furniture street lamps and trees along sidewalks (or the shoulder), signs at junctions.
// Deterministic: the same roads, config and seed give the same mesh.

#include <cstdint>

#include "lidar/mesh.h"
#include "sim/road_geometry.h"
#include "sim/scenario.h"

namespace codiff::lidar {

constexpr float kTerrainZ = -0.02f;
constexpr float kSidewalkHeight = 0.15f;

/// @throws codiff::Error if the network has no lanes (nothing to build a world around).
TriangleMesh BuildStaticWorld(const sim::RoadGeometry& roads, const sim::WorldConfig& config,
                              std::uint64_t seed);

/// A polyline moved sideways by `offset` (positive = left of its direction).
std::vector<Eigen::Vector2d> OffsetPolyline(const std::vector<Eigen::Vector2d>& line,
                                            double offset);

}  // namespace codiff::lidar
