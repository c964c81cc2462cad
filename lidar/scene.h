#pragma once
// The LiDAR world in Embree: the static world in one scene, one prototype scene per actor class,
// and a top-level scene holding the static world and one instance per actor. Each tick Update()
// moves the instances and rebuilds the top level (RTC_BUILD_QUALITY_LOW, RTC_SCENE_FLAG_DYNAMIC);
// with motion blur each instance carries its pose at the start and the end of the sweep, and a ray
// fired at time t into the sweep sees the actors where they are at t.
//
// Only lidar/ sees Embree; its errors become codiff::Error through the device's error callback.
// Internal to lidar/ (and its tests and benchmarks): the public headers (lidar_world.h,
// scanner.h) name Scene only by declaration, so that no other module parses rtcore.h.

#include <embree3/rtcore.h>

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <vector>

#include "lidar/mesh.h"
#include "sim/world_state.h"

namespace codiff::lidar {

/// What a ray hit, in world terms.
struct Surface {
  Material material = Material::kAsphalt;
  std::int32_t label = 0;                             ///< actor uid (>= 0) or SurfaceClass (< 0)
  Eigen::Vector3f normal = Eigen::Vector3f::UnitZ();  ///< unit, world frame
};

/// A move-only owner of an Embree device whose errors throw codiff::Error.
class EmbreeDevice {
 public:
  EmbreeDevice();
  ~EmbreeDevice();
  EmbreeDevice(const EmbreeDevice&) = delete;
  EmbreeDevice& operator=(const EmbreeDevice&) = delete;
  RTCDevice get() const { return device_; }
  /// Throws the error Embree reported since the last check, if any.
  void Check(const char* what) const;

 private:
  RTCDevice device_ = nullptr;
};

class Scene {
 public:
  /// Builds the static world. @throws codiff::Error if the mesh is empty or Embree fails.
  Scene(const TriangleMesh& static_world, bool motion_blur);
  ~Scene();
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;

  /// Places every actor of `world`; with motion blur, also where it will be `sweep_duration`
  /// seconds later (constant velocity). Actors that left are removed.
  void Update(const sim::WorldState& world, double sweep_duration);

  /// Hides one actor (the scanning vehicle itself) until the next call; -1 hides none.
  /// Rebuilds the top level only when the hidden actor changes.
  void Hide(int uid);

  RTCScene handle() const { return top_; }
  bool motion_blur() const { return motion_blur_; }

  /// The surface of a hit: instance id `inst`, primitive `prim`, Embree's unnormalised geometric
  /// normal `ng` (in the instanced scene's frame). Inline: it runs once per return.
  Surface SurfaceOf(unsigned inst, unsigned prim, const Eigen::Vector3f& ng) const {
    Surface surface;
    const InstanceInfo& info = info_[inst];
    if (info.uid < 0) {
      surface.material = static_mesh_.materials[prim];
      surface.label = static_mesh_.labels[prim];
      surface.normal = ng.normalized();
    } else {
      surface.material = prototype_materials_[static_cast<int>(info.cls)][prim];
      surface.label = info.uid;
      // Bring the prototype-frame normal to the world frame: (R S)^-T n.
      surface.normal = (info.normal_to_world * ng).normalized();
    }
    return surface;
  }

  /// Triangles in the static world (for reports).
  std::size_t static_triangles() const { return static_mesh_.size(); }

 private:
  struct Instance {
    RTCGeometry geometry = nullptr;
    unsigned id = RTC_INVALID_GEOMETRY_ID;  ///< geometry id in the top-level scene
    bool seen = false;
  };
  /// What a hit needs to know about the instance it hit, by top-level geometry id.
  struct InstanceInfo {
    int uid = -1;  ///< -1: the static world
    sim::ActorClass cls = sim::ActorClass::kCar;
    Eigen::Matrix3f normal_to_world = Eigen::Matrix3f::Identity();  ///< (R S)^-T
  };
  RTCScene BuildMeshScene(const TriangleMesh& mesh);
  void Commit();

  EmbreeDevice device_;
  bool motion_blur_;
  TriangleMesh static_mesh_;
  RTCScene static_scene_ = nullptr;
  std::array<RTCScene, 6> prototype_scenes_{};
  std::array<std::vector<Material>, 6> prototype_materials_;
  RTCScene top_ = nullptr;
  std::map<int, Instance> instances_;  ///< by actor uid
  std::vector<InstanceInfo> info_;     ///< by top-level geometry id
  int hidden_ = -1;
};

}  // namespace codiff::lidar
