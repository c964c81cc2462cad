#pragma once
// A detector small enough for unit tests: a ±12.8 m grid (64 × 64 pillars) and `width` channels.

#include "pipeline/detector/detector_config.h"

namespace codiff::pipeline {

inline DetectorConfig TinyDetectorConfig(int width = 16) {
  DetectorConfig c;
  c.grid.x_min = c.grid.y_min = -12.8;
  c.grid.x_max = c.grid.y_max = 12.8;
  c.grid.max_pillars = 4096;
  c.network.pillar_channels = width;
  c.network.layers = {1, 1, 1};
  c.network.channels = {width, width, 2 * width};
  c.network.upsample_channels = width;
  return c;
}

}  // namespace codiff::pipeline
