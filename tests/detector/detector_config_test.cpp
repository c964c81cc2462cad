// The detector config's strict reader and its bounds (a config also arrives inside weights files).
#include "pipeline/detector/detector_config.h"

#include <gtest/gtest.h>

#include "pipeline/detector/anchors.h"
#include "sim/error.h"

namespace codiff::pipeline {
namespace {

std::string ErrorOf(const std::string& yaml) {
  try {
    ParseDetectorConfig(yaml, "w.pt (codiff_config)");
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(DetectorConfig, DefaultsRoundTripAndGiveOneAnchorPerHeadCellAndYaw) {
  const DetectorConfig c = ParseDetectorConfig(DetectorConfigToYaml(DetectorConfig{}), "d.yaml");
  EXPECT_EQ(DetectorConfigToYaml(c), DetectorConfigToYaml(DetectorConfig{}));
  EXPECT_EQ(MakeAnchors(c).count, 120 * 120 * 2);
}

// Regression (found by tests/fuzz/detector_config_fuzz): a grid of 240 000 x 240 000 pillars
// passed validation, and MakeAnchors overflowed int computing the anchor count.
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
  EXPECT_EQ(ErrorOf("anchors: {yaws: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16]}"),
            "w.pt (codiff_config): detector field 'anchors.yaws': expected 1..16 yaws");
  EXPECT_EQ(ErrorOf("grid: {x_min: -409.6, x_max: 409.6, y_min: -409.6, y_max: 409.6}"),
            "no error");  // exactly 2048 pillars a side
}

}  // namespace
}  // namespace codiff::pipeline
