#pragma once
// The first cooperative methods (paper §4 baselines):
//   late  — every agent detects on its own sweep; the ego places their boxes in its frame with
//           the poses it believes (received, or calibrated), and one rotated NMS merges them;
//   early — the ego places every received sweep in its frame and runs the detector once on the
//           union of points.
// Frames: each agent's boxes and points are in its LiDAR frame L_j; X_E_Lj = X_W_E⁻¹ · X_W_Lj with
// X_W_E the ego's own believed pose (noisy in the per-frame protocol) and X_W_Lj the sender's.

#include <optional>
#include <utility>
#include <vector>

#include "lidar/point_cloud.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/detector/detector.h"
#include "pipeline/evaluator.h"
#include "pipeline/frames.h"
#include "pipeline/messages.h"
#include "sim/world_state.h"

namespace codiff::pipeline {

/// One agent's boxes (in its L) and the pose the ego places them with.
struct PlacedDetections {
  sim::PlanarPose pose;  ///< believed X_W_Lj
  const std::vector<Detection>* boxes = nullptr;
};

/// The difference between two estimates of the relative pose X_E_Lj = X_W_E⁻¹ X_W_Lj, the first
/// from (ego_a, j_a), the second from (ego_b, j_b): planar translation (m) and yaw (degrees).
std::pair<double, double> RelativePoseError(const sim::PlanarPose& ego_a,
                                            const sim::PlanarPose& j_a,
                                            const sim::PlanarPose& ego_b,
                                            const sim::PlanarPose& j_b);

/// A box of L_j expressed in E, given X_E_Lj; the centre variances are rotated with it.
Detection TransformDetection(const Detection& d, const Eigen::Isometry3d& X_E_Lj, double yaw_E_Lj);

/// X_E_Lj: what moves a sender's points and boxes (in its Lj, believed at `sender_pose`) into
/// the ego's E (believed at `ego_pose`). Every placement of a sender's content goes through it.
Eigen::Isometry3d EgoFromSender(const sim::PlanarPose& ego_pose,
                                const sim::PlanarPose& sender_pose);

/// A sender's boxes (in its Lj, believed at `sender_pose`) placed in the ego's E (believed at
/// `ego_pose`): what late fusion merges.
std::vector<Detection> PlaceDetections(const sim::PlanarPose& ego_pose,
                                       const sim::PlanarPose& sender_pose,
                                       const std::vector<Detection>& boxes);

/// Late fusion: the ego's boxes plus every agent's boxes placed in E, merged by rotated NMS
/// (score order, the detector's IoU threshold and detection cap).
std::vector<Detection> LateFusion(const sim::PlanarPose& ego_pose,
                                  const std::vector<Detection>& ego_boxes,
                                  const std::vector<PlacedDetections>& others,
                                  const PostprocessConfig& postprocess);

/// A grid method's boxes with late fusion's beyond its grid: `inside` as they are, then each box
/// of `late` (late fusion's, in the same E) whose centre lies outside `grid` and whose BEV IoU
/// with every box kept so far is at most `nms_iou`, in `late`'s order. A feature (or early)
/// method sees no farther than the ego's grid, since its map is the ego's; a partner's own boxes
/// reach as far as its grid does, so late fusion warns of what lies ahead of the ego's.
std::vector<Detection> WithLateBeyondGrid(std::vector<Detection> inside,
                                          const std::vector<Detection>& late, const BevRange& grid,
                                          double nms_iou);

/// How late fusion's motion compensation (method "late-mc") finds each box's velocity.
struct MotionCompensation {
  double gate_m = 3.0;      ///< farthest a box moves between two messages (30 m/s at 100 ms)
  double min_speed = 1.0;   ///< m/s: slower boxes are taken as standing (detection jitter)
  double max_speed = 30.0;  ///< m/s: a faster pair is no match
};

/// Box-level motion compensation of a delayed message, as a stand-in for CoBEVFlow among the
/// paper's baselines: each box of the sender's message captured `age_s` seconds ago (`boxes`, in
/// its L at capture) is paired with the nearest box of its message of one tick before
/// (`previous`, `step_s` earlier, in its L of then), placed into the L at capture by the
/// sender's own odometry `X_now_then`; mutual nearest pairs within the gate give a velocity, and
/// the box moves by velocity x age. Unpaired and standing boxes stay where they are.
std::vector<Detection> ExtrapolateBoxes(const std::vector<Detection>& boxes,
                                        const std::vector<Detection>& previous,
                                        const Eigen::Isometry3d& X_now_then, double step_s,
                                        double age_s, const MotionCompensation& config = {});

/// The boxes whose centre lies inside `own_vehicle` (the ego's body in E): senders see the ego and
/// report it, and early fusion's union of points holds it, but the ego is not an object it
/// detects (nor in the ground truth). Applied to the output of every method.
std::vector<Detection> DropOwnVehicle(std::vector<Detection> boxes, const Box3d& own_vehicle);

/// The agent's own vehicle in its LiDAR frame, grown by 0.2 m a side; none for an RSU (or an
/// agent whose actor is not in the frame).
std::optional<Box3d> OwnVehicle(const CooperativeFrame& frame, const AgentFrame& agent);

/// One agent's sweep (in its L) and the pose the ego places it with.
struct PlacedCloud {
  sim::PlanarPose pose;
  const lidar::PointCloud* cloud = nullptr;
};

/// Early fusion's input: the ego's points and every placed sweep in E, shifted to the ego's
/// ground frame G (z + ego_sensor_height).
DetectorSample EarlyFusionSample(const sim::PlanarPose& ego_pose,
                                 const lidar::PointCloud& ego_cloud, double ego_sensor_height,
                                 const std::vector<PlacedCloud>& others);

/// A training sample for early fusion (OpenCOOD trains its early model on fused clouds): agent
/// `ego_index`'s sweep and the sweeps of every other agent within `range` m of it (0: all),
/// placed with their true poses in the ego's ground frame G, and every actor inside the
/// detector's grid with the points of all those sweeps on it (TrainingBox::points).
DetectorSample FusedTrainingSample(const CooperativeFrame& frame, std::size_t ego_index,
                                   const DetectorConfig& config, double range);

/// How `codiff train fusion` draws a cooperative sample.
struct CooperativeSampling {
  double range = 70.0;  ///< m: senders farther from the ego are left out
  int max_senders = 4;  ///< the nearest ones
  /// The believed relative pose of each sender is the true one plus Gaussian noise of σ drawn
  /// per sample uniformly in [sigma_min, sigma_max] (m for x and y, degrees for the heading).
  double sigma_min = 0.2, sigma_max = 0.4;
  /// Each sender's sweep and pose are of tick t − k, k drawn uniformly in 0..max_delay_frames
  /// (the ego's sweep and the boxes stay at t), when the frame of t − k is given.
  int max_delay_frames = 0;
  /// Also give every sender its sweep of tick t with the true pose (DetectorSample::Sender::
  /// truth): the TCM's testbed-only target.
  bool truth = false;
  /// The frame each sender's sweep is given in, as CooperativeConfig::feature_frame: ego moves
  /// it into the ego's frame with its pose (believed, or true for the truth sweep) and gives the
  /// identity as that pose; sender keeps it in the sender's G with the pose to warp by.
  FeatureFrame feature_frame = FeatureFrame::kEgo;
  /// With "ego": the share of senders placed as a calibrating aligner would place them (their
  /// map warped to where the true pose puts it, up to a Gaussian residual of residual_sigma m =
  /// degrees); the others at the believed pose, unwarped. At run time an aligner's correction
  /// warps an ego-frame map by a fraction of a cell, which a model trained only on unwarped
  /// maps has never seen.
  double calibrated_share = 0.5, residual_sigma = 0.15;
};

/// The senders `sampling` gives agent `ego_index` of `frame` (indices into frame.agents): the
/// nearest max_senders within range, nearest first.
std::vector<std::size_t> SampledSenders(const CooperativeFrame& frame, std::size_t ego_index,
                                        const CooperativeSampling& sampling);

/// The `past` of CooperativeTrainingSample for the frame of `tick`: the frames of ticks t − 1 …
/// t − max_delay_frames from `history`, null where it does not hold one.
std::vector<const CooperativeFrame*> PastFrames(const FrameHistory& history, std::int64_t tick,
                                                int max_delay_frames);

/// A training sample for feature fusion: agent `ego_index`'s sweep in its G, its nearest senders
/// (DetectorSample::senders: sweeps in their own G, noisy relative poses), and every actor
/// inside the grid with points of any of those sweeps on it (as FusedTrainingSample). The noise
/// and the delays come from `seed`; `past[k − 1]` is the frame of tick t − k (or null), and a
/// sender drawn a delay whose frame is missing, or absent from it, sends its sweep of t.
DetectorSample CooperativeTrainingSample(const CooperativeFrame& frame, std::size_t ego_index,
                                         const DetectorConfig& config,
                                         const CooperativeSampling& sampling, std::uint64_t seed,
                                         const std::vector<const CooperativeFrame*>& past = {});

}  // namespace codiff::pipeline
