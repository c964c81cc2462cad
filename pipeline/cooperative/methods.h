#pragma once
// The cooperative methods the runner hosts, by name: what each agent sends and how the ego fuses
// it. Every method shares the detector's encoder and heads (pipeline/detector); the aligners
// (pipeline/calib) are a separate axis, so "late" with "pcm" is late fusion on calibrated poses.
//
//   none     ego-only: the ego's detector on its own sweep, nothing received
//   late     boxes: each agent's detections, placed with the believed poses, one rotated NMS
//   early    points: the received sweeps placed in the ego's frame, one detector pass on the union
//   fcooper  features: warped BEV maps, element-wise max (F-Cooper, Chen et al.)
//   attfuse  features: warped BEV maps, per-cell attention across agents (AttFuse, Xu et al.)
//   v2vnet   features: warped BEV maps, learnt message passing with a convolutional GRU (V2VNet,
//            Wang et al.); it has no zero-shot form: its layers need weights trained for it
//   coalign  features of every backbone scale, element-wise max at each (CoAlign's fusion)
//   v2xvit   features: agent-type and delay-aware attention + window attention (V2X-ViT)
//   codiff   features: AttFuse as the base fusion, then CoDiff's Time Calibration Module —
//            latent conditional diffusion conditioned on every agent's latent (pipeline/tcm)
//   codiff-latent  codiff, but each sender sends the TCM codec's latent E(F) (192 / τ channels,
//            1/τ of the map's bits): the ego warps the latent into its frame, decodes it there
//            for the base fusion and takes the warped latent as the TCM's condition
//   codiff-base  codiff's weights without the diffusion: the base fusion through the latent
//            codec, D(E(AttFuse)), then the heads
//
// With the aligners this gives the paper's ablation rows: codiff × pcm is CoDiff (PCM + TCM),
// codiff × none the TCM alone, codiff-base × pcm PCM alone, codiff-base × none neither.
//
// A feature message also carries the sender's boxes (what calibration and the defence read,
// as CoAlign's messages do); its size counts the map only, as the field's tables do.

#include <cstdint>
#include <deque>
#include <functional>
#include <string>
#include <vector>

#include "lidar/point_cloud.h"
#include "pipeline/detector/detector.h"
#include "sim/base/config_io.h"
#include "sim/world_state.h"

namespace codiff::pipeline::fusion {
class WarpedMaps;  // pipeline/fusion/intermediate.h
}  // namespace codiff::pipeline::fusion

namespace codiff::pipeline {

enum class MessageKind { kNothing, kBoxes, kPoints, kFeatures };

/// The frame a sender encodes its feature map in: the ego's (its sweep moved into the ego's
/// believed frame first, OpenCOOD's proj_first) or its own (warped whole by the ego). Named
/// ego | sender.
enum class FeatureFrame { kEgo, kSender };

/// What a method registered at run time receives each frame: what a real receiver has, in the
/// frames it has it in; never a true pose.
struct FusionInput {
  std::string frame;  ///< the frame being fused, as scores name it: "EPISODE:TICK" (or "TICK")
  sim::PlanarPose ego_pose;                           ///< the ego's believed pose X_W_E
  const lidar::PointCloud* ego_cloud = nullptr;       ///< the ego's sweep, in its LiDAR frame E
  double ego_sensor_height = 0.0;                     ///< of E above the ground
  const std::vector<Detection>* ego_boxes = nullptr;  ///< the ego's own detections, in E
  struct Sender {
    int id = 0;
    bool infrastructure = false;  ///< a roadside unit
    sim::PlanarPose pose;         ///< where the ego places it: X_W_Lj as received or calibrated
    bool pose_confirmed = false;  ///< an aligner calibrated it and the defence did not refute it
    double age_s = 0.0;           ///< now minus the time the message says it is from
    const std::vector<Detection>* boxes = nullptr;  ///< what the defence kept, in its Lj
    const lidar::PointCloud* cloud = nullptr;       ///< the points kept, in its Lj
  };
  std::vector<Sender> senders;  ///< every placed sender (refused ones are not here)
  const PostprocessConfig* postprocess = nullptr;  ///< the detector's score threshold and NMS
  /// A feature method's (MessageKind::kFeatures; null for the others): the ego's map and the
  /// placed senders' maps, each encoded as the built-in feature methods' are (the run's detector
  /// and feature_frame), warped into the ego's grid as intermediate fusion warps them
  /// (fusion::WarpMaps), in `senders`' order less the maps the fusion refuses; empty when the
  /// ego's sweep filled no pillar (then the method is not called and gives no boxes).
  const fusion::WarpedMaps* maps = nullptr;
  /// A feature method's: the detector whose encoder made the maps and whose heads decode a fused
  /// one (fusion::DecodeFusedMap); null for the others.
  const Detector* detector = nullptr;
};

/// A registered method's fusion: boxes in the ego's LiDAR frame E.
using FuseFunction = std::function<std::vector<Detection>(const FusionInput&)>;

struct MethodInfo {
  std::string name;
  MessageKind message = MessageKind::kNothing;
  std::string summary;
  /// The fusion has learnt layers of its own: it runs only on weights trained for it.
  bool learnt = false;
  /// The method whose weights it runs on, when not its own (an ablation of that method).
  std::string weights_of;
  /// Each delayed sender's content is moved to now by its objects' velocities between its last
  /// two messages (late-mc's boxes, fcooper-mc's map cells).
  bool compensates_motion = false;
  /// A method registered at run time (RegisterCooperativeMethod): the runner hands it each
  /// frame's FusionInput and scores what it returns. Empty for the built-in methods.
  FuseFunction fuse;
  /// The name its weights say they were trained for: weights_of, or its own.
  const std::string& trained_for() const { return weights_of.empty() ? name : weights_of; }
};

/// Every method, in the order tables list them: the built-in ones, then those registered.
const std::deque<MethodInfo>& CooperativeMethods();

/// Adds a method at run time, after the built-in ones (a user's own): its senders send boxes
/// (MessageKind::kBoxes), points (kPoints) or feature maps (kFeatures: the run's detector's,
/// handed over warped, FusionInput::maps), which is what its message size counts, and `fuse`
/// fuses them. Register before a run starts; entries are never removed.
/// @throws codiff::Error for a name already taken or not a word, kNothing, or no `fuse`.
void RegisterCooperativeMethod(MethodInfo method);

/// "none | late | early | fcooper | attfuse | ..." in the registry's order
std::string CooperativeMethodNames();

/// The method called `name`, or nullptr.
const MethodInfo* FindCooperativeMethod(const std::string& name);

/// Whether `name` is the ego-only method (none): its senders send nothing
/// (MessageKind::kNothing), so it has no aligner, message or fusion to report. False for a name
/// the registry does not hold.
bool IsEgoOnly(const std::string& name);

/// Bits on the channel for one box of a late-fusion message: 7 box parameters, the score and 3
/// variances in float32.
constexpr std::int64_t kBitsPerBox = 11 * 32;
/// Bits for one point of an early-fusion message: x, y, z, intensity in float32.
constexpr std::int64_t kBitsPerPoint = 4 * 32;

}  // namespace codiff::pipeline

template <>
struct codiff::config::EnumTable<codiff::pipeline::FeatureFrame> {
  using Frame = codiff::pipeline::FeatureFrame;
  static constexpr std::array<std::pair<Frame, const char*>, 2> kNames{
      {{Frame::kEgo, "ego"}, {Frame::kSender, "sender"}}};
};
