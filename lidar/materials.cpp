#include "lidar/materials.h"

namespace codiff::lidar {

float Reflectivity(Material m) {
  switch (m) {
    case Material::kAsphalt:
      return 0.10f;
    case Material::kLaneMarking:
      return 0.70f;
    case Material::kConcrete:
      return 0.30f;
    case Material::kBrick:
      return 0.35f;
    case Material::kGlass:
      return 0.05f;  // mostly specular: little comes back
    case Material::kCarPaint:
      return 0.45f;
    case Material::kRubber:
      return 0.04f;
    case Material::kVegetation:
      return 0.50f;
    case Material::kMetal:
      return 0.60f;
    case Material::kSoil:
      return 0.20f;
    case Material::kCount:
      break;
  }
  return 0.0f;
}

const char* MaterialName(Material m) {
  static const char* const kNames[] = {"asphalt",   "lane_marking", "concrete",   "brick", "glass",
                                       "car_paint", "rubber",       "vegetation", "metal", "soil"};
  const auto index = static_cast<unsigned>(m);
  return index < static_cast<unsigned>(Material::kCount) ? kNames[index] : "unknown";
}

const char* LabelName(std::int32_t label) {
  if (label >= 0) return "actor";
  static const char* const kNames[] = {"road",    "lane_marking", "sidewalk",
                                       "terrain", "building",     "vegetation",
                                       "pole",    "sign",         "weather_noise"};
  const int index = -label - 1;
  return index < 9 ? kNames[index] : "unknown";
}

}  // namespace codiff::lidar
