// The Embree scene's actor instances: placed, removed and freed.
#include "lidar/scene.h"

#include <gtest/gtest.h>

#include "lidar/scanner.h"
#include "lidar/sensor_model.h"

namespace codiff::lidar {
namespace {

TriangleMesh Ground() {
  TriangleMesh m;
  m.AddQuad({-100, -100, 0}, {100, -100, 0}, {100, 100, 0}, {-100, 100, 0}, Material::kAsphalt,
            static_cast<std::int32_t>(SurfaceClass::kRoad));
  return m;
}

sim::WorldState WorldWithCars(int count) {
  sim::WorldState world;
  for (int uid = 0; uid < count; ++uid) {
    sim::Actor a;
    a.id = std::to_string(uid);
    a.uid = uid;
    a.size = {5, 1.8, 1.5};
    a.center = {10.0 + 8.0 * uid, 0, 0.75};
    world.actors.push_back(a);
  }
  return world;
}

// Regression: ~Scene did not release the actor instances that were still placed, so every
// destroyed scene leaked them, their prototypes and the Embree device (LeakSanitizer in
// tools/sanitize.sh fails this test without the fix).
TEST(Scene, ActorsPlacedWhenTheSceneDiesAreFreedAndRemovedOnesAreGone) {
  for (int round = 0; round < 3; ++round) {
    Scene scene(Ground(), round == 1);
    scene.Update(WorldWithCars(4), 0.1);
    scene.Update(WorldWithCars(2), 0.1);  // two actors leave: their instances are released here
    ScanRequest request;
    request.pose.position = {0, 0, 1.9};
    sim::SensorConfig vlp16;
    vlp16.model = "vlp16";
    const PointCloud cloud =
        Scanner(MakeSensor(vlp16, "test"), sim::LidarPhysics{}).Scan(&scene, request);
    int kept = 0, gone = 0;
    for (const std::int32_t label : cloud.label) {
      kept += label == 0 || label == 1 ? 1 : 0;
      gone += label >= 2 ? 1 : 0;
    }
    EXPECT_GT(kept, 0) << "the two actors that stay are hit";
    EXPECT_EQ(gone, 0) << "no point may hit an actor that left";
  }
}

}  // namespace
}  // namespace codiff::lidar
