#include "sim/agents.h"

#include <algorithm>
#include <cmath>

#include "sim/base/error.h"

namespace codiff::sim {

namespace {
// Headings within this of the ego's count as driving the same way.
constexpr double kSameWayDegrees = 30.0;

double PlanarDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return (a - b).head<2>().norm();
}
}  // namespace

AgentSelector::AgentSelector(const AgentsConfig& config, std::int64_t seed,
                             std::string scenario_file)
    : config_(config),
      file_(std::move(scenario_file)),
      rng_(static_cast<std::uint64_t>(seed)),
      slots_(static_cast<std::size_t>(config.connected_vehicles)) {
  for (const std::string& name : config_.classes) {
    ActorClass cls = ActorClass::kCar;
    if (ParseActorClass(name, &cls)) classes_.push_back(cls);
  }
}

bool AgentSelector::Eligible(const Actor& actor) const {
  return std::find(classes_.begin(), classes_.end(), actor.cls) != classes_.end();
}

const Actor* AgentSelector::Candidate(const std::vector<const Actor*>& free, const Actor* ego,
                                      const Eigen::Vector3d& near, bool nearest) {
  if (free.empty()) return nullptr;
  if (!nearest) return free[rng_.Below(free.size())];
  // Tiers, best first: within comm_range / 2 of the ego (so that every pair of such vehicles is
  // within comm_range), then within comm_range, then beyond; inside each tier vehicles driving the
  // ego's way come first (they stay together longest), then the nearest, then the lowest id (free
  // is sorted by id and min_element keeps the first of equals).
  const double cos_same_way = std::cos(kSameWayDegrees * M_PI / 180.0);
  auto rank = [&](const Actor* a) {
    const double distance = PlanarDistance(a->center, near);
    const int tier = distance <= 0.5 * config_.comm_range ? 0
                     : distance <= config_.comm_range     ? 2
                                                          : 4;
    const bool along = ego != nullptr && std::cos(a->yaw - ego->yaw) >= cos_same_way;
    return std::make_pair(tier + (along ? 0 : 1), distance);
  };
  return *std::min_element(free.begin(), free.end(),
                           [&](const Actor* a, const Actor* b) { return rank(a) < rank(b); });
}

void AgentSelector::SelectInitial(const std::vector<Actor>& actors,
                                  const std::vector<const Actor*>& eligible) {
  if (eligible.size() < slots_.size()) {
    throw MakeError(file_, ": 'agents.connected_vehicles': ", slots_.size(),
                    " connected vehicles requested but only ", eligible.size(), " of the ",
                    actors.size(), " vehicles present after the warm-up are eligible (classes ",
                    config_.classes.empty() ? "" : config_.classes.front(), "...); ",
                    "raise demand.warmup or the demand, or ask for fewer");
  }
  std::vector<const Actor*> free = eligible;
  const Actor* ego = free[rng_.Below(free.size())];
  for (std::size_t slot = 0; slot < slots_.size(); ++slot) {
    const Actor* chosen =
        slot == 0 ? ego : Candidate(free, ego, ego->center, config_.selection == "cluster");
    slots_[slot] = chosen->id;
    free.erase(std::find(free.begin(), free.end(), chosen));
  }
  last_ego_position_ = ego->center;
}

namespace {

// The actor with this id in `actors` (sorted by id), or nullptr.
const Actor* FindActor(const std::vector<Actor>& actors, const std::string& id) {
  if (id.empty()) return nullptr;
  const auto it =
      std::lower_bound(actors.begin(), actors.end(), id,
                       [](const Actor& a, const std::string& key) { return a.id < key; });
  return it != actors.end() && it->id == id ? &*it : nullptr;
}

}  // namespace

void AgentSelector::SelectNamed(const std::vector<Actor>& actors) {
  for (std::size_t slot = 0; slot < config_.ids.size(); ++slot) {
    const std::string& id = config_.ids[slot];
    if (FindActor(actors, id) == nullptr) {
      throw MakeError(file_, ": 'agents.ids[", slot, "]': no vehicle '", id,
                      "' is on the road at tick 0");
    }
    slots_[slot] = id;
  }
}

// Refills the slots whose vehicle left (or, with replacement out_of_range, drifted away), the
// ego first: the others are placed relative to it.
void AgentSelector::Refill(const std::vector<Actor>& actors,
                           const std::vector<const Actor*>& eligible) {
  const auto find = [&actors](const std::string& id) { return FindActor(actors, id); };
  for (std::size_t slot = 0; slot < slots_.size(); ++slot) {
    const Actor* current = find(slots_[slot]);
    const Actor* ego = slot == 0 ? nullptr : find(slots_[0]);
    // Out of range: beyond comm_range / 2 of the ego, so that all pairs stay within comm_range.
    const double keep_radius = 0.5 * config_.comm_range;
    const bool drifted = current != nullptr && slot > 0 && ego != nullptr &&
                         config_.replacement == "out_of_range" &&
                         PlanarDistance(current->center, ego->center) > keep_radius;
    if (current != nullptr && !drifted) continue;
    std::vector<const Actor*> free;
    for (const Actor* a : eligible) {
      if (std::find(slots_.begin(), slots_.end(), a->id) != slots_.end()) continue;
      // A drifting vehicle is only swapped for one that is itself within the keep radius.
      if (drifted && PlanarDistance(a->center, ego->center) > keep_radius) continue;
      free.push_back(a);
    }
    const Eigen::Vector3d near = ego != nullptr ? ego->center : last_ego_position_;
    const Actor* chosen = Candidate(free, ego, near, slot == 0 || config_.selection == "cluster");
    if (drifted && chosen == nullptr) continue;  // keep it until a better one is near
    const bool was_filled = !slots_[slot].empty();
    slots_[slot] = chosen != nullptr ? chosen->id : std::string();
    if (chosen != nullptr && was_filled) ++replacements_;
  }
}

std::vector<Agent> AgentSelector::Update(const std::vector<Actor>& actors) {
  std::vector<const Actor*> eligible;
  for (const Actor& actor : actors) {
    if (Eligible(actor)) eligible.push_back(&actor);
  }
  const auto find = [&actors](const std::string& id) { return FindActor(actors, id); };

  if (!initialised_) {
    if (!config_.ids.empty()) {
      SelectNamed(actors);
    } else if (!slots_.empty()) {
      SelectInitial(actors, eligible);
    }
    initialised_ = true;
  } else if (config_.ids.empty()) {  // named vehicles keep their slots: a vacant one stays so
    Refill(actors, eligible);
  }

  std::vector<Agent> agents;
  for (std::size_t slot = 0; slot < slots_.size(); ++slot) {
    const Actor* actor = find(slots_[slot]);
    if (actor == nullptr) continue;
    if (slot == 0) last_ego_position_ = actor->center;
    Agent agent;
    agent.id = static_cast<int>(slot);
    agent.kind = AgentKind::kVehicle;
    agent.actor_id = actor->id;
    agent.lidar = MountedLidarPose(*actor, config_.mount);
    agents.push_back(std::move(agent));
  }
  return agents;
}

PlanarPose MountedLidarPose(const Actor& actor, const MountConfig& mount) {
  const double c = std::cos(actor.yaw);
  const double s = std::sin(actor.yaw);
  PlanarPose pose;
  pose.position = {actor.center.x() + c * mount.x - s * mount.y,
                   actor.center.y() + s * mount.x + c * mount.y,
                   actor.center.z() - 0.5 * actor.size.z() + mount.z};
  pose.yaw = actor.yaw;
  return pose;
}

}  // namespace codiff::sim
