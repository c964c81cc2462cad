#pragma once
// The detector's configuration: BEV grid, network widths, the centre head's class groups and
// targets, losses and post-processing — a CPU-sized sibling of OpenCOOD's PointPillars.
// Stored inside every weights file, so a checkpoint always says which architecture it holds.
//
// Frames: the detector works in the agent's ground frame G = its LiDAR frame L shifted down by the
// sensor's mounting height (x forward, y left, z up from the road), so that vehicles (1.9 m mast)
// and RSUs (5.5 m mast) see the same heights.

#include <string>
#include <vector>

#include "pipeline/evaluator.h"
#include "pipeline/tcm/tcm_config.h"
#include "sim/world_state.h"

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

/// The centre head (after CenterPoint, Yin et al.): one heatmap per class group at the head's
/// stride, whose peaks are object centres, and per cell a box code and three log variances.
struct HeadConfig {
  /// Class groups, one heatmap each: class names joined by '+' ("car+van"). Every class a scenario
  /// can spawn must be in exactly one group (sim::ActorClassName gives the names).
  std::vector<std::string> groups{"car+van", "truck+bus", "motorcycle+bicycle"};
  /// Heatmap peaks are Gaussians whose radius (in head cells) keeps a box shifted diagonally by
  /// that much at BEV IoU >= gaussian_overlap with the truth (CenterNet's radius), at least
  /// min_radius.
  double gaussian_overlap = 0.1;
  int min_radius = 2;
  int max_objects = 256;  ///< per sample; more boxes than this are not targets
  /// The box code is learnt in the (2r + 1)² cells around each centre, not at the centre alone, so
  /// that a heatmap peak one cell off still decodes a trained box.
  int regression_radius = 1;
  template <class A>
  void Serialize(A* a) {
    a->Visit("groups", &groups);
    a->Visit("gaussian_overlap", &gaussian_overlap);
    a->Visit("min_radius", &min_radius);
    a->Visit("max_objects", &max_objects);
    a->Visit("regression_radius", &regression_radius);
  }
  /// The heatmap of `cls`, or -1 if no group holds it (the config must have been validated).
  int GroupOf(sim::ActorClass cls) const;
};

struct LossConfig {
  /// CenterNet's focal loss on the heatmap: positives (1 - p)^alpha log p, negatives
  /// (1 - y)^beta p^alpha log(1 - p), y the Gaussian target.
  double heatmap_alpha = 2.0, heatmap_beta = 4.0;
  double regression_weight = 1.0;  ///< L1 on the box code at the regression cells
  double uncertainty_weight = 0.25;
  int min_points = 5;  ///< GT with fewer of this agent's points is not a target (ignored region)
  template <class A>
  void Serialize(A* a) {
    a->Visit("heatmap_alpha", &heatmap_alpha), a->Visit("heatmap_beta", &heatmap_beta);
    a->Visit("regression_weight", &regression_weight);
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

/// The values of DetectorConfig::trained_for: "single", "early" and every feature-fusion method
/// (the cooperative registry's feature methods; a test checks they agree).
const std::vector<std::string>& TrainedForValues();

struct DetectorConfig {
  GridConfig grid;
  NetworkConfig network;
  HeadConfig head;
  LossConfig loss;
  PostprocessConfig postprocess;
  /// What the weights were trained on: "single" (one agent's sweep), "early" (merged sweeps) or
  /// the feature-fusion method whose fused maps the heads learnt (pipeline/cooperative/methods.h).
  std::string trained_for = "single";
  /// Weights of a single-agent detector: trained on one sweep ("single") or on merged sweeps
  /// ("early"), not for a feature-fusion method.
  bool single_agent() const { return trained_for == "single" || trained_for == "early"; }
  /// The Time Calibration Module of weights trained for "codiff" (read only then).
  tcm::TcmConfig tcm;
  template <class A>
  void Serialize(A* a) {
    a->Visit("trained_for", &trained_for);
    a->Visit("grid", &grid);
    a->Visit("network", &network);
    a->Visit("head", &head);
    a->Visit("loss", &loss);
    a->Visit("postprocess", &postprocess);
    a->Visit("tcm", &tcm);
  }

  /// Checks ranges and consistency, with upper bounds (2048 pillars a side, 8 blocks of at most
  /// 64 layers and 1024 channels, 16 class groups) that keep every implied size inside int and
  /// memory. @throws codiff::Error naming `source` and the field.
  void Validate(const std::string& source) const;
  /// The head's stride in pillars (2: the first block halves, the upsampling returns to 1/2).
  static constexpr int kHeadStride = 2;
  int head_nx() const { return grid.nx() / kHeadStride; }
  int head_ny() const { return grid.ny() / kHeadStride; }
  int groups() const { return static_cast<int>(head.groups.size()); }
  /// Channels of the neck's map the heads read (and fusion methods fuse): blocks × upsample.
  int head_channels() const {
    return network.upsample_channels * static_cast<int>(network.channels.size());
  }
  double head_cell() const { return grid.pillar_size * kHeadStride; }  ///< m
};

/// Where a detector is evaluated (EvalOptions::range): boxes, detected or true, count when their
/// centre lies in its grid.
BevRange GridEvalRange(const GridConfig& grid);
/// The ground truth to collect before that filter, in sim::EvaluationConfig::range's layout
/// [x_min, y_min, z_min, x_max, y_max, z_max]: the grid grown by 10 m (z unbounded), so that
/// boxes on its border whose corners stick out are still collected.
std::vector<double> GridTruthRange(const GridConfig& grid);

/// Strict YAML round trip (unknown keys are errors naming `source`).
DetectorConfig ParseDetectorConfig(const std::string& yaml, const std::string& source);
std::string DetectorConfigToYaml(const DetectorConfig& config);

}  // namespace codiff::pipeline
