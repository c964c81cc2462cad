#include "lidar/sensor_model.h"

#include <gtest/gtest.h>

#include "sim/base/error.h"
#include "tests/error_text.h"

namespace codiff::lidar {
namespace {

SensorModel Make(const std::string& model) {
  sim::SensorConfig c;
  c.model = model;
  return MakeSensor(c, "lidar.vehicle");
}

TEST(SensorModel, CatalogueBeamTablesMatchTheMakersFigures) {
  const SensorModel vlp = Make("vlp16");
  ASSERT_EQ(vlp.rings(), 16);
  EXPECT_DOUBLE_EQ(vlp.elevations_deg.front(), -15.0);
  EXPECT_NEAR(vlp.elevations_deg[1] - vlp.elevations_deg[0], 2.0, 1e-12);
  const SensorModel hdl32 = Make("hdl32");
  ASSERT_EQ(hdl32.rings(), 32);
  EXPECT_NEAR(hdl32.elevations_deg[1] - hdl32.elevations_deg[0], 1.333, 1e-3);
  const SensorModel hdl64 = Make("hdl64");
  ASSERT_EQ(hdl64.rings(), 64);
  EXPECT_EQ(hdl64.columns, 2048);
  EXPECT_DOUBLE_EQ(hdl64.elevations_deg.front(), -24.71);
  EXPECT_DOUBLE_EQ(hdl64.elevations_deg.back(), 2.02);
  EXPECT_NEAR(hdl64.elevations_deg[33] - hdl64.elevations_deg[32], 0.34, 0.005);  // upper block
  EXPECT_NEAR(hdl64.elevations_deg[1] - hdl64.elevations_deg[0], 0.51, 0.005);    // lower block
  const SensorModel vls = Make("vls128");
  ASSERT_EQ(vls.rings(), 128);
  EXPECT_DOUBLE_EQ(vls.elevations_deg.front(), -25.0);
  EXPECT_DOUBLE_EQ(vls.elevations_deg.back(), 15.0);
  EXPECT_EQ(Make("os1-128").rings(), 128);
  for (const std::string& name : SensorNames()) {
    const SensorModel m = Make(name);
    for (int r = 1; r < m.rings(); ++r) EXPECT_LT(m.elevations_deg[r - 1], m.elevations_deg[r]);
  }
}

TEST(SensorModel, GenericFromFovOrTableAndOverrides) {
  sim::SensorConfig c;
  c.model = "generic";
  c.channels = 5;
  c.fov_down = -20;
  c.fov_up = 20;
  c.columns = 360;
  c.rate = 20;
  const SensorModel m = MakeSensor(c, "f");
  EXPECT_EQ(m.elevations_deg, (std::vector<double>{-20, -10, 0, 10, 20}));
  EXPECT_EQ(m.columns, 360);
  EXPECT_DOUBLE_EQ(m.sweep_duration(), 0.05);
  c.elevations = {-3, 1, 2};
  EXPECT_EQ(MakeSensor(c, "f").rings(), 3);
}

std::string ErrorOf(const sim::SensorConfig& c) {
  return ErrorText([&] { MakeSensor(c, "lidar.vehicle"); });
}

TEST(SensorModel, BadConfigsAreNamed) {
  sim::SensorConfig c;
  c.model = "hdl65";
  EXPECT_EQ(
      ErrorOf(c),
      "'lidar.vehicle.model': unknown sensor 'hdl65' (known: vlp16 | hdl32 | hdl64 | vls128 | "
      "os1-64 | os1-128 | generic)");
  c.model = "generic";
  c.elevations = {-3, 5, 4};
  EXPECT_EQ(ErrorOf(c), "'lidar.vehicle.elevations[2]': the beam table must rise strictly");
  c.elevations = {-95, 0};
  EXPECT_EQ(ErrorOf(c), "'lidar.vehicle.elevations[0]': expected an angle in (-90, 90) degrees");
  c.elevations.clear();
  c.channels = 0;
  EXPECT_EQ(ErrorOf(c), "'lidar.vehicle.channels': expected at least 1 channel");
  c = sim::SensorConfig{};
  c.columns = -1;
  EXPECT_EQ(ErrorOf(c),
            "'lidar.vehicle.columns': expected 1..100000 columns per revolution, got -1");
}

}  // namespace
}  // namespace codiff::lidar
