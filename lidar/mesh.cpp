#include "lidar/mesh.h"

#include <cmath>

namespace codiff::lidar {

void TriangleMesh::Append(const TriangleMesh& other) {
  const int offset = static_cast<int>(vertices.size());
  vertices.insert(vertices.end(), other.vertices.begin(), other.vertices.end());
  for (const Eigen::Vector3i& t : other.triangles) {
    triangles.emplace_back(t + Eigen::Vector3i::Constant(offset));
  }
  materials.insert(materials.end(), other.materials.begin(), other.materials.end());
  labels.insert(labels.end(), other.labels.begin(), other.labels.end());
}

void TriangleMesh::AddTriangle(const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                               const Eigen::Vector3f& c, Material material, std::int32_t label) {
  const int i = static_cast<int>(vertices.size());
  vertices.insert(vertices.end(), {a, b, c});
  triangles.emplace_back(i, i + 1, i + 2);
  materials.push_back(material);
  labels.push_back(label);
}

void TriangleMesh::AddQuad(const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                           const Eigen::Vector3f& c, const Eigen::Vector3f& d, Material material,
                           std::int32_t label) {
  const int i = static_cast<int>(vertices.size());
  vertices.insert(vertices.end(), {a, b, c, d});
  triangles.emplace_back(i, i + 1, i + 2);
  triangles.emplace_back(i, i + 2, i + 3);
  materials.insert(materials.end(), 2, material);
  labels.insert(labels.end(), 2, label);
}

void TriangleMesh::AddBox(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, Material material,
                          std::int32_t label) {
  const std::vector<Eigen::Vector2f> outline{
      {lo.x(), lo.y()}, {hi.x(), lo.y()}, {hi.x(), hi.y()}, {lo.x(), hi.y()}};
  AddPrism(outline, lo.z(), hi.z(), material, label);
}

void TriangleMesh::AddPrism(const std::vector<Eigen::Vector2f>& outline, float z0, float z1,
                            Material material, std::int32_t label, bool caps) {
  const std::size_t n = outline.size();
  if (n < 3) return;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2f& p = outline[i];
    const Eigen::Vector2f& q = outline[(i + 1) % n];
    AddQuad({p.x(), p.y(), z0}, {q.x(), q.y(), z0}, {q.x(), q.y(), z1}, {p.x(), p.y(), z1},
            material, label);
  }
  if (!caps) return;
  Eigen::Vector2f centroid = Eigen::Vector2f::Zero();
  for (const auto& p : outline) centroid += p;
  centroid /= static_cast<float>(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2f& p = outline[i];
    const Eigen::Vector2f& q = outline[(i + 1) % n];
    AddTriangle({centroid.x(), centroid.y(), z1}, {p.x(), p.y(), z1}, {q.x(), q.y(), z1}, material,
                label);
    AddTriangle({centroid.x(), centroid.y(), z0}, {q.x(), q.y(), z0}, {p.x(), p.y(), z0}, material,
                label);
  }
}

void TriangleMesh::AddCylinder(float x, float y, float r, float z0, float z1, int sides,
                               Material material, std::int32_t label) {
  std::vector<Eigen::Vector2f> outline;
  for (int i = 0; i < sides; ++i) {
    const float a = 2.0f * static_cast<float>(M_PI) * static_cast<float>(i) / sides;
    outline.emplace_back(x + r * std::cos(a), y + r * std::sin(a));
  }
  AddPrism(outline, z0, z1, material, label);
}

void TriangleMesh::AddStrip(const std::vector<Eigen::Vector2d>& line, double width, float z,
                            Material material, std::int32_t label) {
  const double half = 0.5 * width;
  for (std::size_t i = 0; i + 1 < line.size(); ++i) {
    const Eigen::Vector2d& a = line[i];
    const Eigen::Vector2d& b = line[i + 1];
    const Eigen::Vector2d d = b - a;
    const double length = d.norm();
    if (length < 1e-6) continue;
    const Eigen::Vector2d n = Eigen::Vector2d(-d.y(), d.x()) / length * half;
    // Each segment's quad is its own: overlapping corners at bends are harmless for ray casting.
    auto v = [z](const Eigen::Vector2d& p) {
      return Eigen::Vector3f(static_cast<float>(p.x()), static_cast<float>(p.y()), z);
    };
    AddQuad(v(a - n), v(b - n), v(b + n), v(a + n), material, label);
    // Close the wedge that opens on the outside of a bend with the next segment.
    if (i + 2 < line.size()) {
      const Eigen::Vector2d e = line[i + 2] - b;
      if (e.norm() < 1e-6) continue;
      const Eigen::Vector2d m = Eigen::Vector2d(-e.y(), e.x()) / e.norm() * half;
      AddTriangle(v(b), v(b + n), v(b + m), material, label);
      AddTriangle(v(b), v(b - m), v(b - n), material, label);
    }
  }
}

}  // namespace codiff::lidar
