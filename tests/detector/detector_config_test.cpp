// The detector config's strict reader and its bounds (a config also arrives inside weights files).
#include "pipeline/detector/detector_config.h"

#include <gtest/gtest.h>

#include "sim/base/error.h"
#include "tests/error_text.h"

namespace codiff::pipeline {
namespace {

std::string ErrorOf(const std::string& yaml) {
  return ErrorText([&] { ParseDetectorConfig(yaml, "w.pt (codiff_config)"); });
}

TEST(DetectorConfig, DefaultsRoundTripAndPutEveryClassInOneGroup) {
  const DetectorConfig c = ParseDetectorConfig(DetectorConfigToYaml(DetectorConfig{}), "d.yaml");
  EXPECT_EQ(DetectorConfigToYaml(c), DetectorConfigToYaml(DetectorConfig{}));
  EXPECT_EQ(c.head_nx(), 120);
  EXPECT_EQ(c.head.GroupOf(sim::ActorClass::kCar), 0);
  EXPECT_EQ(c.head.GroupOf(sim::ActorClass::kVan), 0);
  EXPECT_EQ(c.head.GroupOf(sim::ActorClass::kTruck), 1);
  EXPECT_EQ(c.head.GroupOf(sim::ActorClass::kBus), 1);
  EXPECT_EQ(c.head.GroupOf(sim::ActorClass::kMotorcycle), 2);
  EXPECT_EQ(c.head.GroupOf(sim::ActorClass::kBicycle), 2);
}

TEST(DetectorConfig, BadClassGroupsAreErrorsNamingTheClass) {
  EXPECT_EQ(ErrorOf("head: {groups: [car+van, truck+lorry]}"),
            "w.pt (codiff_config): detector field 'head.groups': unknown class 'lorry' (expected "
            "car, van, truck, bus, motorcycle or bicycle)");
  EXPECT_EQ(ErrorOf("head: {groups: [car+van, van+bus]}"),
            "w.pt (codiff_config): detector field 'head.groups': class 'van' is in more than one "
            "group");
  EXPECT_EQ(ErrorOf("head: {groups: []}"),
            "w.pt (codiff_config): detector field 'head.groups': expected 1..16 class groups");
}

// Regression (found by tests/fuzz/detector_config_fuzz): a grid of 240 000 x 240 000 pillars
// passed validation, and the anchor count (of the first head) overflowed int.
TEST(DetectorConfig, SizesBeyondTheBoundsAreErrorsNamingTheField) {
  EXPECT_EQ(ErrorOf("grid: {x_min: -48000.0, x_max: 48000.0, y_min: -48000.0, y_max: 48000.0}"),
            "w.pt (codiff_config): detector field 'grid': expected at most 2048 pillars along x "
            "and along y");
  EXPECT_EQ(ErrorOf("grid: {max_pillars: 57601}"),
            "w.pt (codiff_config): detector field 'grid.max_pillars': expected 1..the number of "
            "pillars in the grid");
  EXPECT_EQ(ErrorOf("network: {channels: [32, 64, 2000]}"),
            "w.pt (codiff_config): detector field 'network': expected layers 1..64 and channels "
            "1..1024 per block");
  EXPECT_EQ(ErrorOf("network: {layers: [1, 1, 1, 1, 1, 1, 1, 1, 1], "
                    "channels: [1, 1, 1, 1, 1, 1, 1, 1, 1]}"),
            "w.pt (codiff_config): detector field 'network.layers': expected 1..8 blocks, as many "
            "entries as network.channels");
  EXPECT_EQ(ErrorOf("grid: {x_min: -409.6, x_max: 409.6, y_min: -409.6, y_max: 409.6}"),
            "no error");  // exactly 2048 pillars a side
}

}  // namespace
}  // namespace codiff::pipeline
