#include "lidar/point_cloud.h"

namespace codiff::lidar {

void PointCloud::Reserve(std::size_t n) {
  x.reserve(n);
  y.reserve(n);
  z.reserve(n);
  intensity.reserve(n);
  ring.reserve(n);
  time.reserve(n);
  label.reserve(n);
}

void PointCloud::Clear() {
  x.clear();
  y.clear();
  z.clear();
  intensity.clear();
  ring.clear();
  time.clear();
  label.clear();
}

void PointCloud::Add(float px, float py, float pz, float i, std::uint16_t r, float t,
                     std::int32_t l) {
  x.push_back(px);
  y.push_back(py);
  z.push_back(pz);
  intensity.push_back(i);
  ring.push_back(r);
  time.push_back(t);
  label.push_back(l);
}

}  // namespace codiff::lidar
