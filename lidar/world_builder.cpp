#include "lidar/world_builder.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <set>
#include <string>

#include "sim/base/error.h"
#include "sim/base/random.h"

namespace codiff::lidar {

namespace {

using Label = SurfaceClass;
constexpr std::int32_t L(Label label) { return static_cast<std::int32_t>(label); }

Eigen::Vector2d LeftNormal(const Eigen::Vector2d& d) {
  const double n = d.norm();
  if (n < 1e-9) return Eigen::Vector2d::Zero();
  return Eigen::Vector2d(-d.y(), d.x()) / n;
}

// Lane index from SUMO's "<edge>_<index>" id, or -1.
int LaneIndex(const std::string& id) {
  const std::size_t us = id.rfind('_');
  if (us == std::string::npos || us + 1 >= id.size()) return -1;
  return std::atoi(id.c_str() + us + 1);
}

// Points every `spacing` metres along a polyline, starting `start` metres in, with the direction.
template <typename F>
void WalkPolyline(const std::vector<Eigen::Vector2d>& line, double start, double spacing, F&& at) {
  double next = start;
  double travelled = 0.0;
  for (std::size_t i = 0; i + 1 < line.size(); ++i) {
    const Eigen::Vector2d d = line[i + 1] - line[i];
    const double length = d.norm();
    if (length < 1e-9) continue;
    while (next <= travelled + length) {
      at(line[i] + d * ((next - travelled) / length), d / length);
      next += spacing;
    }
    travelled += length;
  }
}

// Pieces [on] of a polyline, repeating on/off metres (dashed markings).
std::vector<std::vector<Eigen::Vector2d>> Dashes(const std::vector<Eigen::Vector2d>& line,
                                                 double on, double off) {
  std::vector<std::vector<Eigen::Vector2d>> dashes;
  std::vector<Eigen::Vector2d> current;
  double phase = 0.0;  // position within the on+off period
  for (std::size_t i = 0; i + 1 < line.size(); ++i) {
    Eigen::Vector2d a = line[i];
    const Eigen::Vector2d& b = line[i + 1];
    double remaining = (b - a).norm();
    if (remaining < 1e-9) continue;
    const Eigen::Vector2d dir = (b - a) / remaining;
    while (remaining > 1e-9) {
      const bool drawing = phase < on;
      const double step = std::min(remaining, drawing ? on - phase : on + off - phase);
      const Eigen::Vector2d end = a + dir * step;
      if (drawing) {
        if (current.empty()) current.push_back(a);
        current.push_back(end);
      }
      phase += step;
      remaining -= step;
      a = end;
      if (phase >= on && !current.empty()) {
        dashes.push_back(std::move(current));
        current.clear();
      }
      if (phase >= on + off - 1e-9) phase = 0.0;
    }
  }
  if (current.size() >= 2) dashes.push_back(std::move(current));
  return dashes;
}

// A sidewalk: a strip raised to kSidewalkHeight with vertical curb faces on both sides.
void AddRaisedStrip(TriangleMesh* mesh, const std::vector<Eigen::Vector2d>& line, double width) {
  mesh->AddStrip(line, width, kSidewalkHeight, Material::kConcrete, L(Label::kSidewalk));
  for (const double side : {-0.5 * width, 0.5 * width}) {
    const std::vector<Eigen::Vector2d> edge = OffsetPolyline(line, side);
    for (std::size_t i = 0; i + 1 < edge.size(); ++i) {
      const Eigen::Vector3f a(edge[i].x(), edge[i].y(), 0.0f);
      const Eigen::Vector3f b(edge[i + 1].x(), edge[i + 1].y(), 0.0f);
      mesh->AddQuad(a, b, b + Eigen::Vector3f(0, 0, kSidewalkHeight),
                    a + Eigen::Vector3f(0, 0, kSidewalkHeight), Material::kConcrete,
                    L(Label::kSidewalk));
    }
  }
}

void AddTerrain(TriangleMesh* mesh, const sim::RoadGeometry& roads, double margin) {
  const float x0 = static_cast<float>(roads.min.x() - margin);
  const float y0 = static_cast<float>(roads.min.y() - margin);
  const float x1 = static_cast<float>(roads.max.x() + margin);
  const float y1 = static_cast<float>(roads.max.y() + margin);
  mesh->AddQuad({x0, y0, kTerrainZ}, {x1, y0, kTerrainZ}, {x1, y1, kTerrainZ}, {x0, y1, kTerrainZ},
                Material::kSoil, L(Label::kTerrain));
}

std::string EdgeOf(const std::string& lane_id) { return lane_id.substr(0, lane_id.rfind('_')); }

void AddRoads(TriangleMesh* mesh, const sim::RoadGeometry& roads) {
  std::set<std::string> lane_ids;
  for (const sim::LaneGeometry& lane : roads.lanes) lane_ids.insert(lane.id);
  for (const sim::LaneGeometry& lane : roads.lanes) {
    if (lane.sidewalk) {
      AddRaisedStrip(mesh, lane.centerline, lane.width);
      continue;
    }
    mesh->AddStrip(lane.centerline, lane.width, 0.0f, Material::kAsphalt, L(Label::kRoad));
    // A dashed line on the left edge of every lane but the leftmost (index 0 is the rightmost;
    // the next lane of the same edge lies to the left).
    const std::string left_neighbour =
        EdgeOf(lane.id) + "_" + std::to_string(LaneIndex(lane.id) + 1);
    if (lane_ids.count(left_neighbour) == 0) continue;
    for (const auto& dash : Dashes(OffsetPolyline(lane.centerline, 0.5 * lane.width), 3.0, 6.0)) {
      mesh->AddStrip(dash, 0.15, 0.005f, Material::kLaneMarking, L(Label::kLaneMarking));
    }
  }
  for (const sim::JunctionGeometry& junction : roads.junctions) {
    if (junction.outline.size() < 3) continue;
    // Fan from the centre: SUMO's junction shapes are close to convex.
    const Eigen::Vector3f c(junction.center.x(), junction.center.y(), 0.0f);
    const std::size_t n = junction.outline.size();
    for (std::size_t i = 0; i < n; ++i) {
      const auto& p = junction.outline[i];
      const auto& q = junction.outline[(i + 1) % n];
      mesh->AddTriangle(c, {static_cast<float>(p.x()), static_cast<float>(p.y()), 0.0f},
                        {static_cast<float>(q.x()), static_cast<float>(q.y()), 0.0f},
                        Material::kAsphalt, L(Label::kRoad));
    }
  }
}

// Free land: a 1 m raster of the area, with every lane (grown by the setback) and junction drawn.
struct LandMask {
  cv::Mat occupied;  // CV_8U, 255 = road or too close to one
  Eigen::Vector2d origin;
  double resolution = 1.0;

  cv::Point Pixel(const Eigen::Vector2d& p) const {
    return {static_cast<int>(std::floor((p.x() - origin.x()) / resolution)),
            static_cast<int>(std::floor((p.y() - origin.y()) / resolution))};
  }
  bool Free(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi) const {
    const cv::Point a = Pixel(lo), b = Pixel(hi);
    if (a.x < 0 || a.y < 0 || b.x >= occupied.cols || b.y >= occupied.rows) return false;
    return cv::countNonZero(occupied(cv::Rect(a.x, a.y, b.x - a.x + 1, b.y - a.y + 1))) == 0;
  }
};

LandMask MakeLandMask(const sim::RoadGeometry& roads, double margin, double setback) {
  LandMask mask;
  mask.origin = roads.min - Eigen::Vector2d::Constant(margin);
  const Eigen::Vector2d size = roads.max - roads.min + Eigen::Vector2d::Constant(2 * margin);
  mask.occupied = cv::Mat::zeros(static_cast<int>(std::ceil(size.y())) + 1,
                                 static_cast<int>(std::ceil(size.x())) + 1, CV_8U);
  for (const sim::LaneGeometry& lane : roads.lanes) {
    std::vector<cv::Point> points;
    for (const auto& p : lane.centerline) points.push_back(mask.Pixel(p));
    const int thickness = static_cast<int>(std::ceil(lane.width + 2 * setback));
    cv::polylines(mask.occupied, points, false, 255, thickness, cv::LINE_8);
  }
  for (const sim::JunctionGeometry& junction : roads.junctions) {
    std::vector<cv::Point> points;
    for (const auto& p : junction.outline) points.push_back(mask.Pixel(p));
    if (points.size() >= 3)
      cv::fillPoly(mask.occupied, std::vector<std::vector<cv::Point>>{points}, 255);
    cv::circle(mask.occupied, mask.Pixel(junction.center), static_cast<int>(setback + 8), 255, -1);
  }
  return mask;
}

void AddBuildings(TriangleMesh* mesh, const sim::RoadGeometry& roads,
                  const sim::WorldConfig& config, double margin, Rng* rng) {
  const LandMask mask = MakeLandMask(roads, margin, config.building_setback);
  const double lot = config.lot_size;
  for (double y = mask.origin.y(); y + lot <= roads.max.y() + margin; y += lot) {
    for (double x = mask.origin.x(); x + lot <= roads.max.x() + margin; x += lot) {
      // A footprint of 60-95 % of the lot on each side, placed anywhere inside it.
      const double w = lot * (0.6 + 0.35 * rng->Uniform());
      const double d = lot * (0.6 + 0.35 * rng->Uniform());
      const double ox = x + (lot - w) * rng->Uniform();
      const double oy = y + (lot - d) * rng->Uniform();
      const double height =
          config.min_height + (config.max_height - config.min_height) * rng->Uniform();
      const bool brick = rng->Uniform() < 0.4;
      if (!mask.Free({ox, oy}, {ox + w, oy + d})) continue;
      mesh->AddBox(
          {static_cast<float>(ox), static_cast<float>(oy), kTerrainZ},
          {static_cast<float>(ox + w), static_cast<float>(oy + d), static_cast<float>(height)},
          brick ? Material::kBrick : Material::kConcrete, L(Label::kBuilding));
    }
  }
}

// The network's own buildings (SUMO polygons of a building type, a closed-loop scene's corner
// buildings), whether or not random lots are drawn around them.
void AddPolygonBuildings(TriangleMesh* mesh, const sim::RoadGeometry& roads,
                         const sim::WorldConfig& config, Rng* rng) {
  for (const sim::PolygonGeometry& polygon : roads.polygons) {
    if (polygon.type.find("building") == std::string::npos || polygon.outline.size() < 3) continue;
    std::vector<Eigen::Vector2f> outline;
    for (const auto& p : polygon.outline) outline.emplace_back(p.x(), p.y());
    const double height =
        config.min_height + (config.max_height - config.min_height) * rng->Uniform();
    mesh->AddPrism(outline, kTerrainZ, static_cast<float>(height), Material::kConcrete,
                   L(Label::kBuilding));
  }
}

void AddLamp(TriangleMesh* mesh, const Eigen::Vector2d& p, const Eigen::Vector2d& toward_road) {
  const float x = static_cast<float>(p.x()), y = static_cast<float>(p.y());
  mesh->AddCylinder(x, y, 0.12f, 0.0f, 8.0f, 8, Material::kMetal, L(Label::kPole));
  const Eigen::Vector2d arm_end = p + 1.8 * toward_road;
  const Eigen::Vector2f lo = (p.cwiseMin(arm_end).array() - 0.08).matrix().cast<float>();
  const Eigen::Vector2f hi = (p.cwiseMax(arm_end).array() + 0.08).matrix().cast<float>();
  mesh->AddBox({lo.x(), lo.y(), 7.8f}, {hi.x(), hi.y(), 8.0f}, Material::kMetal, L(Label::kPole));
}

void AddTree(TriangleMesh* mesh, const Eigen::Vector2d& p, Rng* rng) {
  const float x = static_cast<float>(p.x()), y = static_cast<float>(p.y());
  const float crown = static_cast<float>(1.2 + 1.0 * rng->Uniform());
  const float top = static_cast<float>(5.0 + 3.0 * rng->Uniform());
  mesh->AddCylinder(x, y, 0.18f, 0.0f, 2.6f, 6, Material::kVegetation, L(Label::kVegetation));
  mesh->AddCylinder(x, y, crown, 2.6f, top, 8, Material::kVegetation, L(Label::kVegetation));
}

void AddSign(TriangleMesh* mesh, const Eigen::Vector2d& p) {
  const float x = static_cast<float>(p.x()), y = static_cast<float>(p.y());
  mesh->AddCylinder(x, y, 0.04f, 0.0f, 2.2f, 6, Material::kMetal, L(Label::kSign));
  mesh->AddBox({x - 0.35f, y - 0.35f, 2.2f}, {x + 0.35f, y + 0.35f, 2.9f}, Material::kMetal,
               L(Label::kSign));
}

void AddFurniture(TriangleMesh* mesh, const sim::RoadGeometry& roads, Rng* rng) {
  std::set<std::string> edges_with_sidewalk;
  for (const sim::LaneGeometry& lane : roads.lanes) {
    if (lane.sidewalk) edges_with_sidewalk.insert(EdgeOf(lane.id));
  }
  for (const sim::LaneGeometry& lane : roads.lanes) {
    // Along sidewalks; on roads without one, along the shoulder of the rightmost lane.
    const bool kerbside = lane.sidewalk || (LaneIndex(lane.id) == 0 &&
                                            edges_with_sidewalk.count(EdgeOf(lane.id)) == 0);
    if (!kerbside) continue;
    // The far side from the traffic: the right of the lane's direction.
    const double outward = lane.sidewalk ? 0.5 * lane.width - 0.4 : 0.5 * lane.width + 1.5;
    const double start = 5.0 + 10.0 * rng->Uniform();
    WalkPolyline(lane.centerline, start, 12.0,
                 [&](const Eigen::Vector2d& p, const Eigen::Vector2d& d) {
                   const Eigen::Vector2d right = -LeftNormal(d);
                   const double u = rng->Uniform();
                   if (u < 0.25) {
                     AddLamp(mesh, p + outward * right, -right);
                   } else if (u < 0.55 && lane.sidewalk) {
                     AddTree(mesh, p + outward * right, rng);
                   }
                 });
  }
  for (const sim::JunctionGeometry& junction : roads.junctions) {
    if (junction.outline.size() < 4) continue;
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector2d corner = junction.outline[rng->Below(junction.outline.size())];
      const Eigen::Vector2d out = corner - junction.center;
      if (out.norm() < 1e-6) continue;
      AddSign(mesh, corner + 2.5 * out.normalized());
    }
  }
}

}  // namespace

std::vector<Eigen::Vector2d> OffsetPolyline(const std::vector<Eigen::Vector2d>& line,
                                            double offset) {
  std::vector<Eigen::Vector2d> out;
  const std::size_t n = line.size();
  for (std::size_t i = 0; i < n; ++i) {
    // Average the normals of the segments meeting at a vertex (mitre-free, fine for gentle bends).
    Eigen::Vector2d normal = Eigen::Vector2d::Zero();
    if (i > 0) normal += LeftNormal(line[i] - line[i - 1]);
    if (i + 1 < n) normal += LeftNormal(line[i + 1] - line[i]);
    if (normal.norm() > 1e-9) normal.normalize();
    out.emplace_back(line[i] + offset * normal);
  }
  return out;
}

TriangleMesh BuildStaticWorld(const sim::RoadGeometry& roads, const sim::WorldConfig& config,
                              std::uint64_t seed) {
  if (roads.lanes.empty()) throw Error("the road network has no lanes: no LiDAR world to build");
  constexpr double kMargin = 60.0;  // world beyond the outermost roads
  Rng rng(seed);
  TriangleMesh mesh;
  AddTerrain(&mesh, roads, kMargin + 200.0);
  AddRoads(&mesh, roads);
  if (config.buildings) AddBuildings(&mesh, roads, config, kMargin, &rng);
  AddPolygonBuildings(&mesh, roads, config, &rng);
  if (config.furniture) AddFurniture(&mesh, roads, &rng);
  return mesh;
}

}  // namespace codiff::lidar
