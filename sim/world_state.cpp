#include "sim/world_state.h"

#include <algorithm>
#include <array>
#include <utility>

#include "sim/sumo_convert.h"

namespace codiff::sim {

namespace {
constexpr std::array<std::pair<ActorClass, const char*>, 6> kClassNames{{
    {ActorClass::kCar, "car"},
    {ActorClass::kVan, "van"},
    {ActorClass::kTruck, "truck"},
    {ActorClass::kBus, "bus"},
    {ActorClass::kMotorcycle, "motorcycle"},
    {ActorClass::kBicycle, "bicycle"},
}};
}  // namespace

const char* ActorClassName(ActorClass c) {
  for (const auto& [cls, name] : kClassNames) {
    if (cls == c) return name;
  }
  return "unknown";
}

bool ParseActorClass(const std::string& name, ActorClass* out) {
  for (const auto& [cls, known] : kClassNames) {
    if (name == known) {
      *out = cls;
      return true;
    }
  }
  return false;
}

bool ActorClassFromSumoVClass(const std::string& vclass, ActorClass* out) {
  static const std::array<std::pair<const char*, ActorClass>, 10> kMap{{
      {"passenger", ActorClass::kCar},
      {"private", ActorClass::kCar},
      {"taxi", ActorClass::kCar},
      {"evehicle", ActorClass::kCar},
      {"delivery", ActorClass::kVan},
      {"truck", ActorClass::kTruck},
      {"trailer", ActorClass::kTruck},
      {"bus", ActorClass::kBus},
      {"motorcycle", ActorClass::kMotorcycle},
      {"bicycle", ActorClass::kBicycle},
  }};
  for (const auto& [name, cls] : kMap) {
    if (vclass == name) {
      *out = cls;
      return true;
    }
  }
  return false;
}

Eigen::Isometry3d PlanarPose::ToIsometry() const {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  X.translation() = position;
  return X;
}

const Actor* WorldState::FindActor(const std::string& id) const {
  const auto it =
      std::lower_bound(actors.begin(), actors.end(), id,
                       [](const Actor& a, const std::string& key) { return a.id < key; });
  return it != actors.end() && it->id == id ? &*it : nullptr;
}

}  // namespace codiff::sim
