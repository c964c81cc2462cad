#pragma once
// The ego's defence against faulty and adversarial senders (sim/attacker.h), in two stages:
//
//   1. where a message enters (MessageGuard::Admit, before any aligner): finite pose, boxes and
//      points; a pose within the channel's range of the ego; plausible box sizes, scores and
//      variances; a stamp neither in the future nor older than the channel's stated delay bound;
//      no stamp and no content (pose, boxes, points) already seen from that sender;
//   2. after calibration, for every aligner (Screen): the sender's boxes and points, placed with
//      the pose the ego believes, against the ego's own sweep (FreeSpaceMap) of the tick the
//      message was calibrated at (a delayed message's capture tick: what it describes is the
//      road of then, where vehicles have since moved; the runner keeps those sweeps): a box whose
//      footprint the ego's beams crossed at body height, or a point where they crossed at its
//      height, is refuted; so is a vehicle sender said to stand where the ego sees free road.
//      Refuted boxes and points are dropped (policy drop | both); a sender with too many refuted
//      boxes or points is refused for this message (reject | both), as is one whose calibration was
//      implausible (the aligner's kImplausibleCorrection).
//
// Both stages work for every aligner, `none` included; what they refuse is counted by reason.

#include <cstdint>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/cooperative/attacks.h"
#include "pipeline/cooperative/free_space.h"

namespace codiff::pipeline {

struct DefenceConfig {
  std::string policy = "both";  ///< off | reject | drop | both (see above)
  double max_range_m = 300.0;   ///< the sender's reach when the channel has no range (m)
  double range_slack_m = 10.0;  ///< m beyond the range still accepted (pose noise)
  double max_length_m = 25.0;   ///< box length; width and height below
  double max_width_m = 5.0;
  double max_height_m = 6.0;
  double min_side_m = 0.2;        ///< every box side at least this
  double max_variance = 100.0;    ///< m², rad²
  double min_score = 0.3;         ///< boxes below count as refuted, but never against the sender
  int min_observed_cells = 4;     ///< a box is tested when the ego observed this many cells of it
  double refuted_fraction = 0.5;  ///< of its footprint cells: the box is refuted
  int reject_min_boxes = 2;       ///< refuse a sender with this many refuted boxes ...
  double reject_box_fraction = 0.2;    ///< ... that are this fraction of its tested boxes
  int reject_min_points = 200;         ///< refuse a sender with this many tested points ...
  double reject_point_fraction = 0.2;  ///< ... of which this fraction is refuted
  /// Under pose noise a box, point or sender position is refuted only where the ego sees no
  /// object within this many standard deviations of how far the channel's noise may have moved
  /// it (PoseNoise), and never nearer than box_clearance / point_clearance.
  double noise_sigmas = 2.5;
  FreeSpaceConfig free_space;
  bool enabled() const { return policy != "off"; }
  template <class A>
  void Serialize(A* a) {
    a->Visit("policy", &policy);
    a->Visit("max_range_m", &max_range_m);
    a->Visit("range_slack_m", &range_slack_m);
    a->Visit("max_length_m", &max_length_m);
    a->Visit("max_width_m", &max_width_m);
    a->Visit("max_height_m", &max_height_m);
    a->Visit("min_side_m", &min_side_m);
    a->Visit("max_variance", &max_variance);
    a->Visit("min_score", &min_score);
    a->Visit("min_observed_cells", &min_observed_cells);
    a->Visit("refuted_fraction", &refuted_fraction);
    a->Visit("reject_min_boxes", &reject_min_boxes);
    a->Visit("reject_box_fraction", &reject_box_fraction);
    a->Visit("reject_min_points", &reject_min_points);
    a->Visit("reject_point_fraction", &reject_point_fraction);
    a->Visit("noise_sigmas", &noise_sigmas);
    a->Visit("free_space", &free_space);
  }
  /// @throws codiff::Error naming `source` and the field.
  void Validate(const std::string& source) const;
};

/// Stage 1, with memory of the stamps and contents each sender sent.
class MessageGuard {
 public:
  /// @param max_delay_frames the channel's stated delay bound. @param range_m its range (0 =
  /// none: config.max_range_m).
  MessageGuard(const DefenceConfig& config, int max_delay_frames, double range_m);

  /// "" when the message may enter, else why not ("non-finite pose", "pose out of range",
  /// "non-finite box", "implausible box", "non-finite points", "stamp in the future",
  /// "stale stamp", "replayed stamp", "replayed content"). `ego_pose` is the ego's believed pose,
  /// `now` the current tick. Remembers the stamp and content of every message it sees. A message
  /// the ego holds from an earlier tick (sim::Transmission::held: on a slow link the newest that
  /// has arrived stays the same for frames) is no replay.
  std::string Admit(const Message& message, const MessageContent& content,
                    const sim::PlanarPose& ego_pose, std::int64_t now);

 private:
  struct Seen {
    std::set<std::int64_t> stamps;
    std::set<std::uint64_t> contents;
  };
  DefenceConfig config_;
  int max_delay_frames_;
  double range_m_;
  std::map<int, Seen> seen_;
};

/// The channel's stated pose noise (sim::Channel::PoseStdDev): the standard deviation of each
/// agent's x and y (m) and yaw (rad), the ego's included. A sender's point at distance d from it,
/// with the sender D from the ego, is then displaced on each axis by about sqrt(2 σt² + σr² (D² + 2
/// d²)): both poses' translations, the ego's yaw turning the sender's position, both yaws turning
/// the point.
struct PoseNoise {
  double sigma_t_m = 0.0, sigma_r_rad = 0.0;
};

/// Stage 2's verdict on one message for one aligner.
struct Screening {
  std::string reject;                        ///< why the whole message is refused, or ""
  std::vector<Detection> boxes;              ///< the boxes kept, in the sender's L
  const lidar::PointCloud* cloud = nullptr;  ///< the points kept, in the sender's L
  std::shared_ptr<lidar::PointCloud> owned;  ///< when points were dropped
  int tested_boxes = 0, refuted_boxes = 0;   ///< boxes with score >= min_score
  int dropped_boxes = 0;                     ///< refuted boxes of any score
  std::int64_t tested_points = 0, refuted_points = 0;
};

/// Screens `content` placed with X_W_E = `ego_pose` and X_W_L = `sender_pose` (the believed
/// poses) against `map`: its boxes and its points (one verdict, whichever fusion uses them). A
/// box or point is refuted only with no object of the ego's within how far `noise` may have
/// moved it (DefenceConfig::noise_sigmas).
Screening Screen(const FreeSpaceMap& map, const sim::PlanarPose& ego_pose,
                 const sim::PlanarPose& sender_pose, const MessageContent& content,
                 const DefenceConfig& config, const PoseNoise& noise = {});

/// Whether the ego's sweep refutes where a vehicle sender says it is: a car-sized footprint
/// (3.6 × 1.5 m, the LiDAR above its centre) at `sender_pose` (believed) is refuted as a box is
/// (FreeSpaceMap::Evaluate, min_observed_cells, refuted_fraction). A stale or shifted pose of a
/// moving sender puts it where the ego sees empty road.
bool SenderPositionRefuted(const FreeSpaceMap& map, const sim::PlanarPose& ego_pose,
                           const sim::PlanarPose& sender_pose, const DefenceConfig& config,
                           const PoseNoise& noise = {});

/// Stage 2 on one message for one aligner.
struct Verdict {
  sim::PlanarPose pose;              ///< to place it with: the calibrated, or the received one
  Screening screening;               ///< what is kept
  std::string reason;                ///< why the message is refused, or ""
  bool calibration_refuted = false;  ///< the calibrated pose was refused, the received one not
};

/// Judges a message received at `received` and calibrated as `c`: refused for an implausible
/// correction, else screened (Screen, and SenderPositionRefuted for a `vehicle` sender) at the
/// calibrated pose; if that refuses it and the received pose differs and passes, the message is
/// kept at the received pose.
Verdict Judge(const FreeSpaceMap& map, const sim::PlanarPose& ego_pose,
              const sim::PlanarPose& received, const calib::AgentCalibration& c, bool vehicle,
              const MessageContent& content, const DefenceConfig& config,
              const PoseNoise& noise = {});

/// Counts of one (aligner, noise level) over a run: messages and refusals, honest (no attack
/// applied) and attacked apart, by reason.
struct DefenceStats {
  std::int64_t honest = 0, honest_rejected = 0, attacked = 0, attacked_rejected = 0;
  std::int64_t honest_boxes_dropped = 0, attacked_boxes_dropped = 0;
  /// Messages whose calibrated pose was refused but their received pose was not (kept at it).
  std::int64_t honest_calibrations_refuted = 0, attacked_calibrations_refuted = 0;
  std::map<std::string, int> honest_reasons, attacked_reasons;
  /// Per screened message: refuted / tested boxes and points (0 when none was tested).
  std::vector<double> honest_refuted, attacked_refuted, honest_points_refuted,
      attacked_points_refuted;
  /// One message: `reason` "" when it was used.
  void Count(bool attacked_message, const std::string& reason);
  /// What the screening of one message found (refuted fractions, drops).
  void Screened(bool attacked_message, const Screening& s, bool calibration_refuted);
  void Add(const DefenceStats& other);  ///< pools `other`'s messages into these (tally.cpp)
};

}  // namespace codiff::pipeline
