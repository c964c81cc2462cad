#include "lidar/scene.h"

#include <cmath>
#include <string>

#include "lidar/actor_meshes.h"
#include "sim/base/error.h"

namespace codiff::lidar {

namespace {

// Embree reports errors through a callback; keep the first one per thread until Check().
thread_local std::string g_embree_error;

void OnEmbreeError(void*, RTCError code, const char* message) {
  if (g_embree_error.empty()) {
    g_embree_error = "Embree error " + std::to_string(static_cast<int>(code)) + ": " +
                     (message != nullptr ? message : "");
  }
}

// X = [R S | t] as Embree's 3x4 column-major float matrix.
void ToEmbree(const Eigen::Matrix3f& linear, const Eigen::Vector3f& t, float out[12]) {
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) out[3 * c + r] = linear(r, c);
  }
  out[9] = t.x();
  out[10] = t.y();
  out[11] = t.z();
}

Eigen::Matrix3f RotationScale(double yaw, const Eigen::Vector3d& size) {
  const Eigen::Matrix3f R =
      Eigen::AngleAxisf(static_cast<float>(yaw), Eigen::Vector3f::UnitZ()).toRotationMatrix();
  return R * size.cast<float>().asDiagonal();
}

}  // namespace

EmbreeDevice::EmbreeDevice() : device_(rtcNewDevice(nullptr)) {
  if (device_ == nullptr) {
    throw MakeError("cannot create an Embree device: ", g_embree_error);
  }
  rtcSetDeviceErrorFunction(device_, OnEmbreeError, nullptr);
}

EmbreeDevice::~EmbreeDevice() {
  if (device_ != nullptr) rtcReleaseDevice(device_);
}

void EmbreeDevice::Check(const char* what) const {
  if (g_embree_error.empty()) return;
  const std::string message = g_embree_error;
  g_embree_error.clear();
  throw MakeError(what, ": ", message);
}

RTCScene Scene::BuildMeshScene(const TriangleMesh& mesh) {
  RTCScene scene = rtcNewScene(device_.get());
  RTCGeometry geometry = rtcNewGeometry(device_.get(), RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_VERTEX, 0,
                                                               RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                                               mesh.vertices.size()));
  auto* indices = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), mesh.size()));
  device_.Check("allocating geometry buffers");
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    for (int k = 0; k < 3; ++k) vertices[3 * i + k] = mesh.vertices[i][k];
  }
  for (std::size_t i = 0; i < mesh.size(); ++i) {
    for (int k = 0; k < 3; ++k) indices[3 * i + k] = static_cast<unsigned>(mesh.triangles[i][k]);
  }
  rtcCommitGeometry(geometry);
  rtcAttachGeometryByID(scene, geometry, 0);
  rtcReleaseGeometry(geometry);
  rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);
  rtcCommitScene(scene);
  device_.Check("building a mesh scene");
  return scene;
}

Scene::Scene(const TriangleMesh& static_world, bool motion_blur)
    : motion_blur_(motion_blur), static_mesh_(static_world) {
  if (static_mesh_.size() == 0) throw Error("the LiDAR scene has no geometry");
  static_scene_ = BuildMeshScene(static_mesh_);
  for (int c = 0; c < 6; ++c) {
    const TriangleMesh prototype = ActorPrototype(static_cast<sim::ActorClass>(c));
    prototype_materials_[c] = prototype.materials;
    prototype_scenes_[c] = BuildMeshScene(prototype);
  }
  top_ = rtcNewScene(device_.get());
  rtcSetSceneFlags(top_, RTC_SCENE_FLAG_DYNAMIC);
  rtcSetSceneBuildQuality(top_, RTC_BUILD_QUALITY_LOW);
  RTCGeometry world = rtcNewGeometry(device_.get(), RTC_GEOMETRY_TYPE_INSTANCE);
  rtcSetGeometryInstancedScene(world, static_scene_);
  float identity[12];
  ToEmbree(Eigen::Matrix3f::Identity(), Eigen::Vector3f::Zero(), identity);
  rtcSetGeometryTransform(world, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, identity);
  rtcCommitGeometry(world);
  const unsigned id = rtcAttachGeometry(top_, world);
  rtcReleaseGeometry(world);
  info_.assign(id + 1, InstanceInfo{});
  Commit();
}

Scene::~Scene() {
  // Each actor instance holds its own reference besides top_'s (taken in Update).
  for (auto& [uid, instance] : instances_) rtcReleaseGeometry(instance.geometry);
  if (top_ != nullptr) rtcReleaseScene(top_);
  for (RTCScene s : prototype_scenes_) {
    if (s != nullptr) rtcReleaseScene(s);
  }
  if (static_scene_ != nullptr) rtcReleaseScene(static_scene_);
}

void Scene::Update(const sim::WorldState& world, double sweep_duration) {
  // The last scan's hidden carrier is visible again: every tick starts with every actor shown.
  Hide(-1);
  for (auto& [uid, instance] : instances_) instance.seen = false;
  for (const sim::Actor& actor : world.actors) {
    Instance& instance = instances_[actor.uid];
    instance.seen = true;
    if (instance.geometry == nullptr) {
      instance.geometry = rtcNewGeometry(device_.get(), RTC_GEOMETRY_TYPE_INSTANCE);
      rtcSetGeometryInstancedScene(instance.geometry,
                                   prototype_scenes_[static_cast<int>(actor.cls)]);
      if (motion_blur_) rtcSetGeometryTimeStepCount(instance.geometry, 2);
      instance.id = rtcAttachGeometry(top_, instance.geometry);
      if (instance.id >= info_.size()) info_.resize(instance.id + 1);
    }
    const Eigen::Matrix3f linear = RotationScale(actor.yaw, actor.size);
    info_[instance.id] = {actor.uid, actor.cls, linear.inverse().transpose()};
    float transform[12];
    ToEmbree(linear, actor.center.cast<float>(), transform);
    rtcSetGeometryTransform(instance.geometry, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, transform);
    if (motion_blur_) {
      const Eigen::Vector3d end = actor.center + actor.velocity * sweep_duration;
      ToEmbree(linear, end.cast<float>(), transform);
      rtcSetGeometryTransform(instance.geometry, 1, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, transform);
    }
    rtcCommitGeometry(instance.geometry);
  }
  for (auto it = instances_.begin(); it != instances_.end();) {
    if (it->second.seen) {
      ++it;
      continue;
    }
    rtcDetachGeometry(top_, it->second.id);
    rtcReleaseGeometry(it->second.geometry);
    info_[it->second.id] = InstanceInfo{};
    it = instances_.erase(it);
  }
  Commit();
}

void Scene::Hide(int uid) {
  if (uid == hidden_) return;
  if (auto it = instances_.find(hidden_); it != instances_.end()) {
    rtcEnableGeometry(it->second.geometry);
  }
  hidden_ = uid;
  if (auto it = instances_.find(hidden_); it != instances_.end()) {
    rtcDisableGeometry(it->second.geometry);
  }
  Commit();
}

void Scene::Commit() {
  rtcCommitScene(top_);
  device_.Check("building the top-level scene");
}

}  // namespace codiff::lidar
