#include "pipeline/frames.h"

#include "sim/base/error.h"

namespace codiff::pipeline {

const AgentFrame* CooperativeFrame::FindAgent(int id) const {
  for (const AgentFrame& agent : agents) {
    if (agent.id == id) return &agent;
  }
  return nullptr;
}

std::size_t CooperativeFrame::IndexOfAgent(int id, const std::string& what) const {
  for (std::size_t a = 0; a < agents.size(); ++a) {
    if (agents[a].id == id) return a;
  }
  throw MakeError(what, ": no agent with id ", id, " at tick ", tick);
}

CooperativeFrame MakeFrame(const sim::WorldState& world, std::vector<lidar::PointCloud> clouds) {
  if (clouds.size() != world.agents.size()) {
    throw MakeError("MakeFrame: ", clouds.size(), " sweeps for ", world.agents.size(), " agents");
  }
  CooperativeFrame frame;
  frame.tick = world.tick;
  frame.time = world.time;
  frame.actors = world.actors;
  for (std::size_t i = 0; i < world.agents.size(); ++i) {
    const sim::Agent& agent = world.agents[i];
    AgentFrame out;
    out.id = agent.id;
    out.kind = agent.kind;
    out.lidar = agent.lidar;
    out.vehicle = agent.lidar;
    if (const sim::Actor* carrier = world.FindActor(agent.actor_id)) {
      out.actor_uid = carrier->uid;
      out.vehicle.position = carrier->center - Eigen::Vector3d(0, 0, carrier->size.z() / 2);
      out.vehicle.yaw = carrier->yaw;
      out.speed = carrier->speed;
    }
    out.cloud = std::move(clouds[i]);
    frame.agents.push_back(std::move(out));
  }
  return frame;
}

}  // namespace codiff::pipeline
