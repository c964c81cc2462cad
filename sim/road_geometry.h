#pragma once
// The static shape of the road network, as SUMO loaded it, for building the LiDAR world:
// lanes (centre lines and widths), sidewalks, junction areas and any polygons (e.g. buildings)
// loaded with the network. World frame W, metres.

#include <Eigen/Core>
#include <string>
#include <vector>

namespace codiff::sim {

struct LaneGeometry {
  std::string id;
  std::vector<Eigen::Vector2d> centerline;  ///< at least 2 points
  double width = 3.2;                       ///< m
  bool sidewalk = false;                    ///< pedestrians only
};

struct JunctionGeometry {
  std::string id;
  Eigen::Vector2d center = Eigen::Vector2d::Zero();
  std::vector<Eigen::Vector2d> outline;  ///< polygon of the junction area (may be empty)
};

struct PolygonGeometry {
  std::string id;
  std::string type;  ///< SUMO's polygon type, e.g. "building"
  std::vector<Eigen::Vector2d> outline;
};

struct RoadGeometry {
  std::vector<LaneGeometry> lanes;  ///< normal lanes only (junction-internal lanes are covered
                                    ///< by the junction areas), sorted by id
  std::vector<JunctionGeometry> junctions;        ///< sorted by id
  std::vector<PolygonGeometry> polygons;          ///< sorted by id
  Eigen::Vector2d min = Eigen::Vector2d::Zero();  ///< bounding box of all lanes and junctions
  Eigen::Vector2d max = Eigen::Vector2d::Zero();
};

}  // namespace codiff::sim
