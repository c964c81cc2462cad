#include "pipeline/ground_truth.h"

#include <cmath>
#include <unordered_map>

#include "sim/base/error.h"
#include "sim/sumo_convert.h"

namespace codiff::pipeline {

std::vector<GroundTruthBox> GroundTruth(const CooperativeFrame& frame, std::size_t ego_index,
                                        const sim::EvaluationConfig& config, double comm_range) {
  if (ego_index >= frame.agents.size()) throw Error("GroundTruth: no such ego");
  const AgentFrame& ego = frame.agents[ego_index];
  const Eigen::Isometry3d X_L_W = ego.lidar.ToIsometry().inverse();
  const std::vector<double>& r = config.range;

  // Points on each actor, per agent (labels are actor uids).
  std::vector<std::unordered_map<int, int>> counts(frame.agents.size());
  std::vector<bool> in_range(frame.agents.size());
  for (std::size_t a = 0; a < frame.agents.size(); ++a) {
    const AgentFrame& agent = frame.agents[a];
    const double distance = (agent.lidar.position - ego.lidar.position).head<2>().norm();
    in_range[a] = comm_range <= 0 || distance <= comm_range;
    for (const std::int32_t label : agent.cloud.label) {
      if (label >= 0) ++counts[a][label];
    }
  }

  std::vector<GroundTruthBox> boxes;
  for (const sim::Actor& actor : frame.actors) {
    if (actor.uid == ego.actor_uid) continue;
    GroundTruthBox box;
    box.uid = actor.uid;
    box.cls = actor.cls;
    box.center = X_L_W * actor.center;
    box.size = actor.size;
    box.yaw = sim::WrapAngle(actor.yaw - ego.lidar.yaw);
    // All 8 corners inside the range in x and y. OpenCOOD's test-time filter
    // (mask_boxes_outside_range_numpy, 8 corners) checks z as well, against the LiDAR's
    // [-3, 1] m, and so drops vehicles taller than about 2.9 m on a 1.9 m mount; here a bus
    // is an object to find like any other (codiff eval --opencood counts what it drops).
    const double c = std::cos(box.yaw), s = std::sin(box.yaw);
    bool inside = true;
    for (const int u : {-1, 1}) {
      for (const int v : {-1, 1}) {
        const double x = box.center.x() + 0.5 * (u * box.size.x() * c - v * box.size.y() * s);
        const double y = box.center.y() + 0.5 * (u * box.size.x() * s + v * box.size.y() * c);
        inside = inside && x >= r[0] && x <= r[3] && y >= r[1] && y <= r[4];
      }
    }
    if (!inside) continue;
    for (std::size_t a = 0; a < frame.agents.size(); ++a) {
      const auto it = counts[a].find(actor.uid);
      const int n = it == counts[a].end() ? 0 : it->second;
      box.points_per_agent.push_back(n);
      box.visible = box.visible || (in_range[a] && n >= config.min_points);
    }
    box.distance = box.center.head<2>().norm();
    boxes.push_back(std::move(box));
  }
  return boxes;
}

}  // namespace codiff::pipeline
