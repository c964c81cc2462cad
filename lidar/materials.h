#pragma once
// Surfaces of the LiDAR world: what each triangle is made of (its reflectivity at 905 nm) and what
// a point that hits it is labelled as.

#include <cstdint>

namespace codiff::lidar {

enum class Material : std::uint8_t {
  kAsphalt,
  kLaneMarking,
  kConcrete,
  kBrick,
  kGlass,
  kCarPaint,
  kRubber,
  kVegetation,
  kMetal,
  kSoil,
  kCount
};

/// Diffuse reflectivity in [0, 1] at the LiDAR wavelength (typical values: asphalt ~0.1, concrete
/// ~0.3, white paint ~0.7, foliage ~0.5 in the near infrared).
float Reflectivity(Material m);
const char* MaterialName(Material m);

/// Point labels: >= 0 is the uid of the actor hit (sim::Actor::uid); negative is a static class.
enum class SurfaceClass : std::int32_t {
  kRoad = -1,
  kLaneMarking = -2,
  kSidewalk = -3,
  kTerrain = -4,
  kBuilding = -5,
  kVegetation = -6,
  kPole = -7,
  kSign = -8,
  kWeatherNoise = -9,  ///< a false return from fog or rain droplets
};
constexpr std::int32_t kLowestLabel = -9;

/// "road", "building", ... for a negative label; "actor" for labels >= 0.
const char* LabelName(std::int32_t label);

}  // namespace codiff::lidar
