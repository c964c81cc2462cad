#pragma once
// The single-agent 3D detector: PointPillars with a centre head (per class group heatmaps, box
// code, uncertainty), on the CPU (libtorch).
//
//   Detector detector = Detector::Load("models/pointpillars_cpu.pt");
//   std::vector<Detection> boxes = detector.DetectInLidarFrame(cloud, sensor_height);  // in the
//   sweep's L
//
// Boxes carry the predicted variances of their centre (x, y) and heading, which the pose
// calibration (pipeline/calib) uses as information matrices. No torch type appears here.
//
// The feature interface (frozen: every fusion model is trained on it). The backbone's output,
// before the 1×1 heads, is a BEV map of blocks × upsample_channels channels (3 × 64 = 192 with the
// shipped config) over head_ny × head_nx cells (120 × 120): stride 2 pillars = head_cell() =
// 0.8 m, in the agent's ground frame G (x forward, y left, from the LiDAR's foot on the road);
// cell (ix, iy) covers x_min + [ix, ix + 1) · 0.8 m, y_min + [iy, iy + 1) · 0.8 m, row-major with
// y as rows (network.h: HeadOutput::features). Its values are post-ReLU (>= 0); an empty pillar
// scatters zeros into the canvas.

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "lidar/point_cloud.h"
#include "pipeline/bev_box.h"
#include "pipeline/detector/center_head.h"
#include "pipeline/detector/detector_config.h"
#include "pipeline/frames.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

struct Detection {
  Box3d box;           ///< in the frame of the input (L for a sweep)
  double score = 0.0;  ///< sigmoid confidence
  Eigen::Vector3d variance = Eigen::Vector3d::Zero();  ///< of x, y (m²) and yaw (rad²)
};

/// One agent's sweep in the detector's ground frame G (L shifted down by the sensor height), with
/// the ground-truth boxes when it is used for training.
struct DetectorSample {
  std::vector<float> x, y, z, intensity;
  std::vector<TrainingBox> boxes;  ///< in G; points = this agent's points on the actor
  /// Feature-fusion training only: whether this agent is a roadside unit, and the agents whose
  /// maps it fuses.
  bool infrastructure = false;
  struct Sender {
    std::vector<float> x, y, z, intensity;  ///< its sweep in its own G
    double x_m = 0, y_m = 0, yaw = 0;       ///< its G in this sample's G, as the ego believes
    double delay_s = 0;                     ///< the sweep's age (s): of tick t − k
    bool infrastructure = false;            ///< a roadside unit
    /// Whether the pose was placed as a calibrating aligner would (CooperativeSampling::
    /// calibrated_share); an unconfirmed sender is fused as at run time (PlacedMap::
    /// pose_confirmed).
    bool pose_confirmed = true;
    /// The testbed's clean target of the TCM (CooperativeSampling::truth): the sender's sweep of
    /// tick t in its own G and its true pose then, in this sample's G; empty `x` when not asked.
    struct Truth {
      std::vector<float> x, y, z, intensity;
      double x_m = 0, y_m = 0, yaw = 0;
    } truth;
  };
  std::vector<Sender> senders;
};

/// Moves points in the plane, in place: (x, y) → A (x, y) + t, heights untouched — a rigid move
/// from one frame into another, or an augmentation's mirrored, scaled turn.
void MapPlanarPoints(const Eigen::Matrix2f& A, const Eigen::Vector2f& t, std::vector<float>* x,
                     std::vector<float>* y);

/// The sweep's points in G. @param sensor_height m above the road.
DetectorSample MakeSample(const lidar::PointCloud& cloud, double sensor_height);

/// A training sample for agent `agent_index` of `frame`: its sweep and every actor whose BEV box
/// lies inside the detector's grid, with the agent's point count on it.
DetectorSample MakeTrainingSample(const CooperativeFrame& frame, std::size_t agent_index,
                                  const DetectorConfig& config);

/// Checks that every class the scenario's demand can spawn (a share > 0 in demand.mix) is in a
/// class group of the detector's head. @throws codiff::Error naming the scenario file, the class
/// and `weights` (where the config came from).
void RequireKnownClasses(const DetectorConfig& config, const sim::Scenario& scenario,
                         const std::string& weights);

/// Every actor whose BEV box lies inside the detector's grid around agent `agent_index`, in its G,
/// with the points that the agents marked in `counted` (frame.agents' order) put on it; actors
/// with none of those points are left out.
std::vector<TrainingBox> TrainingBoxes(const CooperativeFrame& frame, std::size_t agent_index,
                                       const DetectorConfig& config,
                                       const std::vector<bool>& counted);

/// The height of an agent's LiDAR above the road (the world's ground is z = 0).
double SensorHeight(const AgentFrame& agent);

/// Boxes of the ground frame G (detector outputs, fused ones included) into the sensor's L: G
/// is L lowered by the sensor's height, so only z changes.
void GroundToLidar(double sensor_height, std::vector<Detection>* boxes);

/// Threads libtorch uses for the detector's tensors (process-wide).
void SetDetectorThreads(int threads);

/// How well the predicted variances describe the real errors: over detections matched to a
/// ground-truth box (BEV IoU >= `iou`), the fraction whose centre error lies within 1 σ, per
/// coordinate (|e_x| <= σ_x and, separately, |e_y| <= σ_y, pooled; 0.683 for a calibrated
/// Gaussian) and for the heading (over the full circle).
struct UncertaintyCoverage {
  std::int64_t matched = 0;
  double centre_within_1sigma = 0.0;
  double yaw_within_1sigma = 0.0;
  double median_centre_error = 0.0;  ///< m, per coordinate
  double median_centre_sigma = 0.0;  ///< m, per coordinate
};
UncertaintyCoverage MeasureCoverage(const std::vector<std::vector<Detection>>& detections,
                                    const std::vector<std::vector<Box3d>>& ground_truth,
                                    double iou = 0.5);

class Detector;
namespace net {
class PointPillarsNetImpl;
PointPillarsNetImpl& Network(Detector& detector);
const PointPillarsNetImpl& Network(const Detector& detector);
}  // namespace net

class Detector {
 public:
  /// A detector with freshly initialised weights (seeded). @throws codiff::Error on a bad config.
  explicit Detector(const DetectorConfig& config, std::uint64_t seed = 1);
  ~Detector();
  Detector(Detector&&) noexcept;
  Detector& operator=(Detector&&) noexcept;
  Detector(const Detector&) = delete;
  Detector& operator=(const Detector&) = delete;

  /// Adds a cooperative method's layers to a fresh detector (pipeline/fusion's
  /// AttachMethodLayers), before its weights are read.
  using AttachLayers = std::function<void(Detector*)>;

  /// @throws codiff::Error naming the file if it is missing, corrupt, holds weights of another
  ///         architecture, or holds layers of a method that `attach` did not add.
  static Detector Load(const std::string& path, const AttachLayers& attach = {});
  /// Weights and the config that built them; written atomically.
  void Save(const std::string& path) const;

  /// Boxes in L, after the score threshold and rotated NMS. An empty cloud gives no boxes; points
  /// outside the grid or non-finite are ignored.
  std::vector<Detection> DetectInLidarFrame(const lidar::PointCloud& cloud,
                                            double sensor_height) const;
  /// Boxes in G for a prepared sample. `max_pillars` > 0 overrides the config's cap (early
  /// fusion's union of sweeps fills more pillars than one sweep; the network does not change).
  std::vector<Detection> DetectInGroundFrame(const DetectorSample& sample,
                                             int max_pillars = 0) const;

  /// Takes the weights of `other` (a fine-tune's start). Its grid, network and head must equal
  /// this detector's but for the pillar budget, which the network does not depend on; loss and
  /// post-processing settings stay this detector's. @throws codiff::Error naming `source` and the
  /// first differing section.
  void CopyWeightsFrom(const Detector& other, const std::string& source);

  const DetectorConfig& config() const;
  std::int64_t parameter_count() const;
  /// Every parameter's values, flattened in the network's order (parameter_count() of them).
  std::vector<float> Weights() const;

 private:
  // The network and its config; network.h's Network() and Forward() are the torch side's way
  // in. Not thread-safe: one detector runs one forward pass at a time.
  struct State;
  friend net::PointPillarsNetImpl& net::Network(Detector& detector);
  friend const net::PointPillarsNetImpl& net::Network(const Detector& detector);
  std::unique_ptr<State> state_;
};

}  // namespace codiff::pipeline
