#pragma once
// The content part of the channel's attacks (sim/attacker.h), applied where the receiving ego
// holds each sender's detections and sweep: ghost vehicles (boxes for late fusion, a box-shaped
// cluster of points for early fusion) and non-finite boxes or points. Pose offsets, non-finite
// poses and replays are the channel's (sim/channel.h); a replayed message's content is the
// sender's data of the old tick, which the runner looks up by the transmission's delay.
//
// Frames: boxes and points in the sender's LiDAR frame L (x forward, y left, z up, metres); ghost
// placement in the world W from the ego's true pose and the true actors (the attacker is given
// what the simulator knows: the strongest ghost is one on road the ego sees).

#include <memory>
#include <vector>

#include "lidar/point_cloud.h"
#include "pipeline/detector/detector.h"
#include "pipeline/frames.h"
#include "pipeline/messages.h"
#include "sim/base/random.h"
#include "sim/channel.h"

namespace codiff::pipeline {

/// What a message carries: the sender's boxes and sweep, in its L.
struct MessageContent {
  std::vector<Detection> boxes;
  const lidar::PointCloud* cloud = nullptr;  ///< the sender's sweep, or `owned` when corrupted
  std::shared_ptr<lidar::PointCloud> owned;  ///< a corrupted copy (ghost points, non-finite)
};

/// The content `message` carries when its sender detected `boxes` on `sweep`, with the content
/// attack of its transmission applied (none for honest messages). `sent` and `ego` are the tick
/// the message was sent at and the ego then (a ghost attacker places its vehicles from them: it
/// cannot know where the road will be free when its message arrives).
MessageContent SentContent(const Message& message, const std::vector<Detection>& boxes,
                           const lidar::PointCloud& sweep, const CooperativeFrame& sent,
                           const AgentFrame& ego, const sim::Channel& channel);

/// Up to `count` ghost vehicles in W on road the ego's sweep hit (road or lane-marking points
/// 8–45 m from it), each clear of every actor by 1.5 m and of the other ghosts, heading as the
/// nearest actor (or at random): car-sized boxes, z from the road point.
std::vector<Box3d> PlaceGhosts(const AgentFrame& ego, const std::vector<sim::Actor>& actors,
                               int count, Rng* rng);

/// Adds to `cloud` (in L) points on the faces of `box` (in L) that face a sensor at L's origin,
/// every ~0.35° as seen from it (at least 0.1 m apart), as a LiDAR would put them.
void AddBoxPoints(const Box3d& box, lidar::PointCloud* cloud);

}  // namespace codiff::pipeline
