#pragma once
// The detector's configuration: BEV grid, network widths, anchors, target assignment, losses and
// post-processing — a CPU-sized sibling of OpenCOOD's PointPillars.
// Stored inside every weights file, so a checkpoint always says which architecture it holds.
//
// Frames: the detector works in the agent's ground frame G = its LiDAR frame L shifted down by the
// sensor's mounting height (x forward, y left, z up from the road), so that vehicles (1.9 m mast)
// and RSUs (5.5 m mast) see the same heights.

#include <string>
#include <vector>

namespace codiff::pipeline {

struct GridConfig {
  double x_min = -48.0, x_max = 48.0;  ///< m, in G
  double y_min = -48.0, y_max = 48.0;
  double z_min = -0.5, z_max = 4.5;  ///< m above the road; points outside are dropped
  double pillar_size = 0.4;          ///< m, square pillars
  int max_points_per_pillar = 32;
  int max_pillars = 16000;
  template <class A>
  void Serialize(A* a) {
    a->Visit("x_min", &x_min), a->Visit("x_max", &x_max);
    a->Visit("y_min", &y_min), a->Visit("y_max", &y_max);
    a->Visit("z_min", &z_min), a->Visit("z_max", &z_max);
    a->Visit("pillar_size", &pillar_size);
    a->Visit("max_points_per_pillar", &max_points_per_pillar);
    a->Visit("max_pillars", &max_pillars);
  }
  int nx() const;  ///< pillars along x
  int ny() const;  ///< pillars along y
};

struct NetworkConfig {
  int pillar_channels = 32;                ///< PFN output
  std::vector<int> layers{3, 3, 3};        ///< convolutions per backbone block
  std::vector<int> channels{32, 64, 128};  ///< per block; each block halves the resolution
  int upsample_channels = 64;              ///< per block, at the head's stride (2)
  template <class A>
  void Serialize(A* a) {
    a->Visit("pillar_channels", &pillar_channels);
    a->Visit("layers", &layers);
    a->Visit("channels", &channels);
    a->Visit("upsample_channels", &upsample_channels);
  }
};

struct AnchorConfig {
  std::vector<double> size{3.9, 1.6, 1.56};  ///< l, w, h (m)
  double z = 0.78;                           ///< m above the road (box centre)
  std::vector<double> yaws{0.0, 90.0};       ///< degrees; anchors per cell
  double positive_iou = 0.6;                 ///< axis-aligned BEV IoU for a positive anchor
  double negative_iou = 0.45;                ///< below: negative; between: ignored
  template <class A>
  void Serialize(A* a) {
    a->Visit("size", &size);
    a->Visit("z", &z);
    a->Visit("yaws", &yaws);
    a->Visit("positive_iou", &positive_iou);
    a->Visit("negative_iou", &negative_iou);
  }
};

struct LossConfig {
  double focal_alpha = 0.25, focal_gamma = 2.0;
  double regression_weight = 2.0;
  double smooth_l1_beta = 1.0 / 9.0;
  double direction_weight = 0.2;
  double uncertainty_weight = 0.25;
  int min_points = 5;  ///< GT with fewer of this agent's points is not a target (ignored region)
  template <class A>
  void Serialize(A* a) {
    a->Visit("focal_alpha", &focal_alpha), a->Visit("focal_gamma", &focal_gamma);
    a->Visit("regression_weight", &regression_weight);
    a->Visit("smooth_l1_beta", &smooth_l1_beta);
    a->Visit("direction_weight", &direction_weight);
    a->Visit("uncertainty_weight", &uncertainty_weight);
    a->Visit("min_points", &min_points);
  }
};

struct PostprocessConfig {
  double score_threshold = 0.2;
  double nms_iou = 0.15;  ///< rotated BEV IoU (OpenCOOD's 0.15)
  int pre_nms_top = 1000;
  int max_detections = 100;
  template <class A>
  void Serialize(A* a) {
    a->Visit("score_threshold", &score_threshold);
    a->Visit("nms_iou", &nms_iou);
    a->Visit("pre_nms_top", &pre_nms_top);
    a->Visit("max_detections", &max_detections);
  }
};

struct DetectorConfig {
  GridConfig grid;
  NetworkConfig network;
  AnchorConfig anchors;
  LossConfig loss;
  PostprocessConfig postprocess;
  template <class A>
  void Serialize(A* a) {
    a->Visit("grid", &grid);
    a->Visit("network", &network);
    a->Visit("anchors", &anchors);
    a->Visit("loss", &loss);
    a->Visit("postprocess", &postprocess);
  }

  /// Checks ranges and consistency, with upper bounds (2048 pillars a side, 8 blocks of at most
  /// 64 layers and 1024 channels, 16 anchor yaws) that keep every implied size inside int and
  /// memory. @throws codiff::Error naming `source` and the field.
  void Validate(const std::string& source) const;
  /// The head's stride in pillars (2: the first block halves, the upsampling returns to 1/2).
  static constexpr int kHeadStride = 2;
  int head_nx() const { return grid.nx() / kHeadStride; }
  int head_ny() const { return grid.ny() / kHeadStride; }
  int anchors_per_cell() const { return static_cast<int>(anchors.yaws.size()); }
};

/// Where a detector is evaluated: boxes, detected or true, count when their centre lies in its
/// grid — [x_min, y_min, x_max, y_max] of EvalOptions::range.
std::vector<double> GridEvalRange(const GridConfig& grid);
/// The ground truth to collect before that filter, in sim::EvaluationConfig::range's layout
/// [x_min, y_min, z_min, x_max, y_max, z_max]: the grid grown by 10 m (z unbounded), so that
/// boxes on its border whose corners stick out are still collected.
std::vector<double> GridTruthRange(const GridConfig& grid);

/// Strict YAML round trip (unknown keys are errors naming `source`).
DetectorConfig ParseDetectorConfig(const std::string& yaml, const std::string& source);
std::string DetectorConfigToYaml(const DetectorConfig& config);

}  // namespace codiff::pipeline
