#include "pipeline/detector/detector_config.h"

#include <algorithm>
#include <cmath>

#include "sim/base/config_io.h"
#include "sim/base/error.h"

namespace codiff::pipeline {

int GridConfig::nx() const { return static_cast<int>(std::lround((x_max - x_min) / pillar_size)); }
int GridConfig::ny() const { return static_cast<int>(std::lround((y_max - y_min) / pillar_size)); }

namespace {

void Require(bool ok, const std::string& source, const char* field,
             const std::string& expectation) {
  if (!ok) throw MakeError(source, ": detector field '", field, "': expected ", expectation);
}

constexpr double kMaxPillarsPerSide = 2048;
constexpr int kMaxChannels = 1024;
constexpr std::size_t kMaxBlocks = 8;
constexpr int kMaxLayers = 64;
constexpr std::size_t kMaxGroups = 16;
constexpr int kClassCount = 6;  // sim::ActorClass

std::vector<std::string> SplitGroup(const std::string& group) {
  std::vector<std::string> names;
  std::size_t start = 0;
  while (start <= group.size()) {
    const std::size_t plus = std::min(group.find('+', start), group.size());
    names.push_back(group.substr(start, plus - start));
    start = plus + 1;
  }
  return names;
}

bool Divides(double length, double step) {
  const double n = length / step;
  return std::abs(n - std::round(n)) < 1e-6;
}

// The grid's pillar size, extents and caps.
void ValidateGrid(const GridConfig& g, const std::string& source) {
  Require(g.pillar_size > 0.0 && g.pillar_size <= 2.0, source, "grid.pillar_size",
          "a size in (0, 2] m");
  Require(g.x_max > g.x_min && g.y_max > g.y_min && g.z_max > g.z_min, source, "grid",
          "x_min < x_max, y_min < y_max, z_min < z_max");
  // Upper bounds keep every size the config implies (heatmaps, BEV image, tensors) far inside int
  // and memory: a config also arrives inside weights files, which are outside input.
  Require((g.x_max - g.x_min) / g.pillar_size <= kMaxPillarsPerSide &&
              (g.y_max - g.y_min) / g.pillar_size <= kMaxPillarsPerSide,
          source, "grid", "at most 2048 pillars along x and along y");
  Require(g.max_points_per_pillar >= 1 && g.max_points_per_pillar <= 256, source,
          "grid.max_points_per_pillar", "1..256");
  Require(g.max_pillars >= 1 && g.max_pillars <= g.nx() * g.ny(), source, "grid.max_pillars",
          "1..the number of pillars in the grid");
}

// The network's blocks and channels, and a grid that halves once per block.
void ValidateNetwork(const NetworkConfig& network, const GridConfig& g, const std::string& source) {
  Require(network.pillar_channels >= 1 && network.pillar_channels <= kMaxChannels, source,
          "network.pillar_channels", "1..1024");
  Require(!network.layers.empty() && network.layers.size() <= kMaxBlocks &&
              network.layers.size() == network.channels.size(),
          source, "network.layers", "1..8 blocks, as many entries as network.channels");
  for (std::size_t i = 0; i < network.layers.size(); ++i) {
    Require(network.layers[i] >= 1 && network.layers[i] <= kMaxLayers && network.channels[i] >= 1 &&
                network.channels[i] <= kMaxChannels,
            source, "network", "layers 1..64 and channels 1..1024 per block");
  }
  Require(network.upsample_channels >= 1 && network.upsample_channels <= kMaxChannels, source,
          "network.upsample_channels", "1..1024");
  // Needs at least one block (checked above): the grid must halve that many times.
  const double cell =
      g.pillar_size * DetectorConfig::kHeadStride * (1 << (network.channels.size() - 1));
  Require(Divides(g.x_max - g.x_min, cell) && Divides(g.y_max - g.y_min, cell), source, "grid",
          "x and y extents that are multiples of pillar_size * 2^blocks");
}

// The head's class groups: known classes, each in one group at most.
void ValidateGroups(const HeadConfig& head, const std::string& source) {
  Require(!head.groups.empty() && head.groups.size() <= kMaxGroups, source, "head.groups",
          "1..16 class groups");
  std::vector<int> owner(kClassCount, -1);
  for (std::size_t group = 0; group < head.groups.size(); ++group) {
    const std::vector<std::string> names = SplitGroup(head.groups[group]);
    Require(!names.empty(), source, "head.groups", "class names joined by '+' (\"car+van\")");
    for (const std::string& name : names) {
      sim::ActorClass cls{};
      if (!sim::ParseActorClass(name, &cls)) {
        throw MakeError(source, ": detector field 'head.groups': unknown class '", name,
                        "' (expected car, van, truck, bus, motorcycle or bicycle)");
      }
      if (owner[static_cast<int>(cls)] >= 0) {
        throw MakeError(source, ": detector field 'head.groups': class '", name,
                        "' is in more than one group");
      }
      owner[static_cast<int>(cls)] = static_cast<int>(group);
    }
  }
}

// The head's target shapes, the loss's weights and the post-processing's thresholds.
void ValidateTraining(const HeadConfig& head, const LossConfig& loss,
                      const PostprocessConfig& postprocess, const std::string& source) {
  Require(head.gaussian_overlap > 0 && head.gaussian_overlap < 1, source, "head.gaussian_overlap",
          "(0, 1)");
  Require(head.min_radius >= 0 && head.min_radius <= 16, source, "head.min_radius", "0..16 cells");
  Require(head.max_objects >= 1 && head.max_objects <= 4096, source, "head.max_objects", "1..4096");
  Require(head.regression_radius >= 0 && head.regression_radius <= 4, source,
          "head.regression_radius", "0..4 cells");
  Require(loss.heatmap_alpha >= 0 && loss.heatmap_beta >= 0, source, "loss.heatmap_*", ">= 0");
  Require(loss.regression_weight >= 0 && loss.uncertainty_weight >= 0, source, "loss.*_weight",
          ">= 0");
  Require(loss.min_points >= 1, source, "loss.min_points", ">= 1");
  Require(postprocess.score_threshold >= 0 && postprocess.score_threshold < 1, source,
          "postprocess.score_threshold", "[0, 1)");
  Require(postprocess.nms_iou > 0 && postprocess.nms_iou <= 1, source, "postprocess.nms_iou",
          "(0, 1]");
  Require(postprocess.pre_nms_top >= 1 && postprocess.max_detections >= 1, source, "postprocess",
          "pre_nms_top and max_detections >= 1");
}

}  // namespace

const std::vector<std::string>& TrainedForValues() {
  static const std::vector<std::string> kValues{"single",  "early",  "fcooper", "attfuse",
                                                "coalign", "v2vnet", "v2xvit",  "codiff"};
  return kValues;
}

void DetectorConfig::Validate(const std::string& source) const {
  const std::vector<std::string>& uses = TrainedForValues();
  std::string listed;
  for (const std::string& u : uses) listed += (listed.empty() ? "" : " | ") + u;
  Require(std::find(uses.begin(), uses.end(), trained_for) != uses.end(), source, "trained_for",
          listed);
  ValidateGrid(grid, source);
  ValidateNetwork(network, grid, source);
  ValidateGroups(head, source);
  ValidateTraining(head, loss, postprocess, source);
  if (trained_for == tcm::kTrainedFor) {
    tcm.Validate(source, network.upsample_channels * static_cast<int>(network.channels.size()));
  }
}

int HeadConfig::GroupOf(sim::ActorClass cls) const {
  for (std::size_t g = 0; g < groups.size(); ++g) {
    for (const std::string& name : SplitGroup(groups[g])) {
      sim::ActorClass c{};
      if (sim::ParseActorClass(name, &c) && c == cls) return static_cast<int>(g);
    }
  }
  return -1;
}

BevRange GridEvalRange(const GridConfig& g) { return {g.x_min, g.y_min, g.x_max, g.y_max}; }

std::vector<double> GridTruthRange(const GridConfig& g) {
  const double margin = 10.0;
  return {g.x_min - margin, g.y_min - margin, -1e9, g.x_max + margin, g.y_max + margin, 1e9};
}

DetectorConfig ParseDetectorConfig(const std::string& yaml, const std::string& source) {
  DetectorConfig config = config::ReadConfigText<DetectorConfig>(yaml, source);
  config.Validate(source);
  return config;
}

std::string DetectorConfigToYaml(const DetectorConfig& config) {
  return config::YamlWriter::WriteStruct(config);
}

}  // namespace codiff::pipeline
