#pragma once
// A tiny analytic LiDAR for the cooperative tests: a flat road (z = 0 in W) and box-shaped
// vehicles, cast from one agent's sensor with a fixed beam table. Points in the agent's L, with
// labels as the real scanner writes them (road, or the actor's uid).

#include <cmath>
#include <limits>
#include <vector>

#include "lidar/materials.h"
#include "pipeline/frames.h"
#include "pipeline/messages.h"
#include "sim/channel.h"

namespace codiff::pipeline::testing {

inline sim::Actor Car(int uid, double x, double y, double yaw) {
  sim::Actor a;
  a.id = std::to_string(uid);
  a.uid = uid;
  a.size = {4.5, 1.8, 1.5};
  a.center = {x, y, 0.75};
  a.yaw = yaw;
  return a;
}

inline sim::PlanarPose Pose(double x, double y, double z, double yaw) {
  sim::PlanarPose p;
  p.position = {x, y, z};
  p.yaw = yaw;
  return p;
}

// Distance along the unit ray (o, d) to the box `a` (slabs in its frame), or +inf.
inline double HitBox(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const sim::Actor& a) {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(a.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d lo = R.transpose() * (o - a.center), ld = R.transpose() * d;
  double t0 = 0, t1 = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    const double h = a.size[k] / 2;
    if (std::abs(ld[k]) < 1e-12) {
      if (std::abs(lo[k]) > h) return std::numeric_limits<double>::infinity();
      continue;
    }
    double ta = (-h - lo[k]) / ld[k], tb = (h - lo[k]) / ld[k];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return std::numeric_limits<double>::infinity();
  }
  return t0 > 0 ? t0 : std::numeric_limits<double>::infinity();
}

/// The sweep of a sensor at `pose` (X_W_L): 32 beams from -24.8° to +2°, 900 columns, 80 m.
inline lidar::PointCloud Sweep(const sim::PlanarPose& pose, const std::vector<sim::Actor>& actors) {
  lidar::PointCloud cloud;
  const Eigen::Isometry3d X_W_L = pose.ToIsometry();
  const Eigen::Vector3d o = pose.position;
  for (int ring = 0; ring < 32; ++ring) {
    const double elevation = (-24.8 + ring * 26.8 / 31) * M_PI / 180;
    for (int col = 0; col < 900; ++col) {
      const double azimuth = col * 2 * M_PI / 900;
      const Eigen::Vector3d d_l(std::cos(elevation) * std::cos(azimuth),
                                std::cos(elevation) * std::sin(azimuth), std::sin(elevation));
      const Eigen::Vector3d d = X_W_L.linear() * d_l;
      double best = d.z() < 0 ? -o.z() / d.z() : std::numeric_limits<double>::infinity();
      int label = static_cast<int>(lidar::SurfaceClass::kRoad);
      for (const sim::Actor& a : actors) {
        const double t = HitBox(o, d, a);
        if (t < best) best = t, label = a.uid;
      }
      if (!(best < 80)) continue;
      const Eigen::Vector3d p = best * d_l;
      cloud.Add(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()),
                0.5f, static_cast<std::uint16_t>(ring), 0.0f, label);
    }
  }
  cloud.pose = pose;
  return cloud;
}

/// An agent of a frame, with its sweep of `actors`.
inline AgentFrame Agent(int id, const sim::PlanarPose& lidar,
                        const std::vector<sim::Actor>& actors) {
  AgentFrame a;
  a.id = id;
  a.lidar = lidar;
  a.vehicle = lidar;
  a.vehicle.position.z() = 0;
  a.cloud = Sweep(lidar, actors);
  return a;
}

/// A channel in which agent 1 is an attacker of `kind` at its default strength (none if empty).
inline sim::Channel AttackerChannel(const std::string& kind = "",
                                    const std::string& field = "pose") {
  sim::ChannelConfig c;
  if (!kind.empty()) {
    sim::AttackerConfig a;
    a.agents = {1};
    a.kind = config::ParseEnum<sim::AttackKind>(kind, "attack kind");  // named as a user names it
    a.field = field;
    c.attackers = {a};
  }
  return sim::Channel(c);
}

/// Agent `index`'s message (in frame.agents) to agent 0 at the frame's tick; its `data` is null
/// (it would point into a history that is gone).
inline Message ReceiveFrom(const CooperativeFrame& frame, const sim::Channel& channel,
                           std::size_t index = 1) {
  FrameHistory history(2);
  history.Push(frame);
  Message m = Receive(history, 0, channel)[index];
  m.data = nullptr;
  return m;
}

}  // namespace codiff::pipeline::testing
