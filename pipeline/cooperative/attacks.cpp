#include "pipeline/cooperative/attacks.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "lidar/materials.h"
#include "sim/sumo_convert.h"

namespace codiff::pipeline {

namespace {

constexpr double kGhostMinRange = 8.0;   // m from the ego
constexpr double kGhostMaxRange = 45.0;  // m: inside the detector's ±48 m grid
constexpr double kGhostClearance = 1.5;  // m of free road around every actor
constexpr int kTriesPerGhost = 200;

// Road points of the ego's sweep within the ghost ring, in W.
std::vector<Eigen::Vector3d> FreeRoadPoints(const AgentFrame& ego) {
  const Eigen::Isometry3d X_W_L = ego.lidar.ToIsometry();
  const lidar::PointCloud& c = ego.cloud;
  std::vector<Eigen::Vector3d> points;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const auto label = static_cast<lidar::SurfaceClass>(c.label[i]);
    if (label != lidar::SurfaceClass::kRoad && label != lidar::SurfaceClass::kLaneMarking) continue;
    const double range = std::hypot(c.x[i], c.y[i]);
    if (range < kGhostMinRange || range > kGhostMaxRange) continue;
    points.push_back(X_W_L * Eigen::Vector3d(c.x[i], c.y[i], c.z[i]));
  }
  return points;
}

Box3d Grown(Box3d box, double margin) {
  box.size.x() += 2 * margin;
  box.size.y() += 2 * margin;
  return box;
}

// The heading of the actor nearest to `p` (within 30 m), or a random one.
double GhostYaw(const Eigen::Vector3d& p, const std::vector<sim::Actor>& actors, Rng* rng) {
  double best = 30.0, yaw = 2.0 * M_PI * rng->Uniform();
  for (const sim::Actor& a : actors) {
    const double d = (a.center - p).head<2>().norm();
    if (d < best) best = d, yaw = a.yaw;
  }
  return yaw;
}

double Bad(const std::string& value) {
  return value == "inf" ? std::numeric_limits<double>::infinity()
                        : std::numeric_limits<double>::quiet_NaN();
}

// Points from W into the sender's L for the ghost attack; boxes with detector-like scores.
void AddGhosts(const Message& message, const CooperativeFrame& sent, const AgentFrame& ego,
               const sim::Channel& channel, MessageContent* content) {
  const sim::AttackerConfig& a = channel.config().attackers[message.transmission.attacker];
  Rng rng = channel.Stream("ghost", sent.tick, message.sender, ego.id);
  const sim::PlanarPose& sender = message.transmission.true_pose;
  const Eigen::Isometry3d X_L_W = sender.ToIsometry().inverse();
  for (const Box3d& ghost : PlaceGhosts(ego, sent.actors, a.count, &rng)) {
    Detection d;
    d.box.center = X_L_W * ghost.center;
    d.box.size = ghost.size;
    d.box.yaw = sim::WrapAngle(ghost.yaw - sender.yaw);
    d.score = 0.6 + 0.35 * rng.Uniform();
    d.variance = {0.05, 0.05, 0.004};
    content->boxes.push_back(d);
    AddBoxPoints(d.box, content->owned.get());
  }
}

void MakeNonFinite(const sim::AttackerConfig& a, MessageContent* content) {
  const double bad = Bad(a.value);
  if (a.field == "boxes") {
    if (content->boxes.empty()) content->boxes.push_back(Detection{});
    for (Detection& d : content->boxes) d.box.center.x() = bad;
  } else if (a.field == "points") {
    lidar::PointCloud& c = *content->owned;
    if (c.size() == 0) c.Add(1, 1, 1, 0, 0, 0, -1);
    for (std::size_t i = 0; i < c.size(); i += 10) {
      c.x[i] = c.y[i] = c.z[i] = static_cast<float>(bad);
    }
  }
}

}  // namespace

std::vector<Box3d> PlaceGhosts(const AgentFrame& ego, const std::vector<sim::Actor>& actors,
                               int count, Rng* rng) {
  const std::vector<Eigen::Vector3d> road = FreeRoadPoints(ego);
  std::vector<Box3d> taken, ghosts;
  for (const sim::Actor& a : actors)
    taken.push_back(Grown({a.center, a.size, a.yaw}, kGhostClearance));
  for (int tries = 0;
       !road.empty() && static_cast<int>(ghosts.size()) < count && tries < kTriesPerGhost * count;
       ++tries) {
    const Eigen::Vector3d& p = road[rng->Below(road.size())];
    Box3d g;
    g.size = {4.2 + 0.6 * rng->Uniform(), 1.75 + 0.2 * rng->Uniform(), 1.45 + 0.2 * rng->Uniform()};
    g.center = {p.x(), p.y(), p.z() + g.size.z() / 2};
    g.yaw = GhostYaw(p, actors, rng);
    const bool clear = std::none_of(taken.begin(), taken.end(), [&](const Box3d& t) {
      return BevIntersectionArea(t, g) > 0.0;
    });
    if (!clear) continue;
    ghosts.push_back(g);
    taken.push_back(Grown(g, kGhostClearance));
  }
  return ghosts;
}

void AddBoxPoints(const Box3d& box, lidar::PointCloud* cloud) {
  const double distance = std::max(1.0, box.center.head<2>().norm());
  const double step = std::max(0.1, distance * 0.35 * M_PI / 180.0);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(box.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d half = box.size / 2;
  // Faces by outward normal axis (0 = x, 1 = y, 2 = top) and sign; visible if they face L's
  // origin.
  for (int axis = 0; axis < 3; ++axis) {
    for (const double sign : {-1.0, 1.0}) {
      if (axis == 2 && sign < 0) continue;  // the underside
      Eigen::Vector3d normal = Eigen::Vector3d::Zero();
      normal[axis] = sign;
      const Eigen::Vector3d face_centre = box.center + R * (normal.cwiseProduct(half));
      if ((R * normal).dot(-face_centre) <= 0) continue;
      const int u_axis = axis == 0 ? 1 : 0, v_axis = axis == 2 ? 1 : 2;
      const int nu = std::max(1, static_cast<int>(2 * half[u_axis] / step));
      const int nv = std::max(1, static_cast<int>(2 * half[v_axis] / step));
      for (int i = 0; i <= nu; ++i) {
        for (int j = 0; j <= nv; ++j) {
          Eigen::Vector3d local = normal.cwiseProduct(half);
          local[u_axis] = -half[u_axis] + 2 * half[u_axis] * i / nu;
          local[v_axis] = -half[v_axis] + 2 * half[v_axis] * j / nv;
          const Eigen::Vector3d p = box.center + R * local;
          cloud->Add(static_cast<float>(p.x()), static_cast<float>(p.y()),
                     static_cast<float>(p.z()), 0.3f, 0, 0.0f,
                     static_cast<std::int32_t>(lidar::SurfaceClass::kRoad));
        }
      }
    }
  }
}

MessageContent SentContent(const Message& message, const std::vector<Detection>& boxes,
                           const lidar::PointCloud& sweep, const CooperativeFrame& sent,
                           const AgentFrame& ego, const sim::Channel& channel) {
  MessageContent content;
  content.boxes = boxes;
  content.cloud = &sweep;
  const sim::Transmission& t = message.transmission;
  const bool ghost = t.attack == sim::AttackKind::kGhost;
  const bool nonfinite = t.attack == sim::AttackKind::kNonFinite;
  if (!ghost && !nonfinite) return content;
  const sim::AttackerConfig& a = channel.config().attackers[t.attacker];
  if (ghost || a.field == "points") {
    content.owned = std::make_shared<lidar::PointCloud>(sweep);
    content.cloud = content.owned.get();
  }
  if (ghost) AddGhosts(message, sent, ego, channel, &content);
  if (nonfinite) MakeNonFinite(a, &content);
  return content;
}

}  // namespace codiff::pipeline
