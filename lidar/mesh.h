#pragma once
// Triangle meshes for the LiDAR world, built on the CPU before they go to Embree. Every triangle
// carries a material and a label so that a hit can be turned into intensity and ground truth.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "lidar/materials.h"

namespace codiff::lidar {

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3i> triangles;  ///< vertex indices, counter-clockwise seen from outside
  std::vector<Material> materials;         ///< per triangle
  std::vector<std::int32_t> labels;        ///< per triangle (SurfaceClass for the static world)

  std::size_t size() const { return triangles.size(); }
  void Append(const TriangleMesh& other);
  void AddTriangle(const Eigen::Vector3f& a, const Eigen::Vector3f& b, const Eigen::Vector3f& c,
                   Material material, std::int32_t label);
  void AddQuad(const Eigen::Vector3f& a, const Eigen::Vector3f& b, const Eigen::Vector3f& c,
               const Eigen::Vector3f& d, Material material, std::int32_t label);
  /// An axis-aligned box [lo, hi].
  void AddBox(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, Material material,
              std::int32_t label);
  /// A vertical prism: the 2D polygon `outline` (counter-clockwise) from z0 to z1, with top and
  /// bottom caps (fan-triangulated: the outline must be star-shaped around its centroid).
  void AddPrism(const std::vector<Eigen::Vector2f>& outline, float z0, float z1, Material material,
                std::int32_t label, bool caps = true);
  /// A regular n-gon prism (a pole or a trunk) of radius r centred at (x, y).
  void AddCylinder(float x, float y, float r, float z0, float z1, int sides, Material material,
                   std::int32_t label);
  /// A horizontal strip of the given width along a polyline at height z (roads, markings).
  void AddStrip(const std::vector<Eigen::Vector2d>& line, double width, float z, Material material,
                std::int32_t label);
};

}  // namespace codiff::lidar
