#include "lidar/actor_meshes.h"

namespace codiff::lidar {

namespace {

using V = Eigen::Vector3f;
constexpr std::int32_t kActor = 0;  // replaced by the actor's uid at hit time

void Box(TriangleMesh* m, float x0, float y0, float z0, float x1, float y1, float z1,
         Material mat) {
  m->AddBox({x0, y0, z0}, {x1, y1, z1}, mat, kActor);
}

void Wheels(TriangleMesh* m, float front, float rear, float half_width, float radius) {
  for (const float x : {front, rear}) {
    for (const float y : {half_width - 0.1f, -half_width}) {
      Box(m, x - 0.07f, y, -0.5f, x + 0.07f, y + 0.1f, -0.5f + radius, Material::kRubber);
    }
  }
}

// A cabin whose windscreen and rear window slope: bottom [xb0, xb1], top [xt0, xt1], in y ±hw.
void Cabin(TriangleMesh* m, float xb0, float xb1, float xt0, float xt1, float hw, float z0,
           float z1) {
  const V b0(xb0, -hw, z0), b1(xb1, -hw, z0), b2(xb1, hw, z0), b3(xb0, hw, z0);
  const V t0(xt0, -hw, z1), t1(xt1, -hw, z1), t2(xt1, hw, z1), t3(xt0, hw, z1);
  const Material g = Material::kGlass;
  m->AddQuad(b0, b1, t1, t0, g, kActor);                    // right side
  m->AddQuad(b2, b3, t3, t2, g, kActor);                    // left side
  m->AddQuad(b1, b2, t2, t1, g, kActor);                    // windscreen
  m->AddQuad(b3, b0, t0, t3, g, kActor);                    // rear window
  m->AddQuad(t0, t1, t2, t3, Material::kCarPaint, kActor);  // roof
}

}  // namespace

TriangleMesh ActorPrototype(sim::ActorClass cls) {
  TriangleMesh m;
  switch (cls) {
    case sim::ActorClass::kCar:
      Box(&m, -0.5f, -0.5f, -0.32f, 0.5f, 0.5f, 0.08f, Material::kCarPaint);  // body
      Cabin(&m, -0.36f, 0.2f, -0.28f, 0.02f, 0.44f, 0.08f, 0.5f);
      Wheels(&m, 0.32f, -0.32f, 0.46f, 0.32f);
      break;
    case sim::ActorClass::kVan:
      Box(&m, -0.5f, -0.5f, -0.36f, 0.3f, 0.5f, 0.5f, Material::kCarPaint);  // box body
      Box(&m, 0.3f, -0.5f, -0.36f, 0.5f, 0.5f, 0.0f, Material::kCarPaint);   // nose
      Cabin(&m, 0.3f, 0.42f, 0.3f, 0.3f, 0.46f, 0.0f, 0.38f);                // windscreen
      Wheels(&m, 0.34f, -0.34f, 0.46f, 0.25f);
      break;
    case sim::ActorClass::kTruck:
      Box(&m, 0.22f, -0.48f, -0.3f, 0.5f, 0.48f, 0.25f, Material::kCarPaint);  // cab
      Cabin(&m, 0.22f, 0.46f, 0.22f, 0.4f, 0.48f, 0.25f, 0.42f);               // cab windows
      Box(&m, -0.5f, -0.5f, -0.25f, 0.18f, 0.5f, 0.5f, Material::kMetal);      // cargo box
      Wheels(&m, 0.38f, -0.38f, 0.46f, 0.22f);
      Wheels(&m, -0.22f, -0.22f, 0.46f, 0.22f);
      break;
    case sim::ActorClass::kBus:
      Box(&m, -0.5f, -0.5f, -0.38f, 0.5f, 0.5f, 0.05f, Material::kCarPaint);
      Box(&m, -0.49f, -0.49f, 0.05f, 0.49f, 0.49f, 0.38f, Material::kGlass);  // window band
      Box(&m, -0.5f, -0.5f, 0.38f, 0.5f, 0.5f, 0.5f, Material::kCarPaint);    // roof
      Wheels(&m, 0.3f, -0.3f, 0.46f, 0.16f);
      break;
    case sim::ActorClass::kMotorcycle:
    case sim::ActorClass::kBicycle: {
      const bool motor = cls == sim::ActorClass::kMotorcycle;
      for (const float x : {0.32f, -0.32f}) {  // wheels
        Box(&m, x - 0.18f, -0.08f, -0.5f, x + 0.18f, 0.08f, -0.05f, Material::kRubber);
      }
      Box(&m, -0.35f, -0.12f, -0.2f, 0.35f, 0.12f, motor ? 0.05f : -0.1f, Material::kMetal);
      Box(&m, -0.2f, -0.5f, 0.0f, 0.1f, 0.5f, 0.35f, Material::kConcrete);   // rider's torso
      Box(&m, -0.1f, -0.2f, 0.35f, 0.08f, 0.2f, 0.5f, Material::kConcrete);  // head
      break;
    }
  }
  return m;
}

}  // namespace codiff::lidar
