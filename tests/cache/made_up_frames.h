#pragma once
// Made-up cooperative frames and episodes for the training cache's tests (the frame level's and
// the latent level's): no simulation, every value drawn from a seed.

#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/cache/frame_cache.h"
#include "pipeline/frames.h"
#include "sim/base/random.h"

namespace codiff::pipeline {

// A frame of made-up data: two vehicles and an RSU with `points` each, the floats of every
// kind a sweep can hold (negative zero, subnormals, huge values), and negative labels.
inline CooperativeFrame MadeUpFrame(std::int64_t tick, bool history_only, std::uint64_t seed,
                                    int points = 50) {
  Rng rng(seed);
  CooperativeFrame f;
  f.tick = tick;
  f.time = 0.1 * static_cast<double>(tick) + 1e-13;
  f.history_only = history_only;
  for (int a = 0; a < 2; ++a) {
    sim::Actor actor;
    actor.id = "veh" + std::to_string(a);
    actor.uid = a;
    actor.cls = a == 0 ? sim::ActorClass::kCar : sim::ActorClass::kTruck;
    actor.center = {rng.Uniform() * 100, -rng.Uniform(), 0.8};
    actor.size = {4.5, 1.8, 1.6};
    actor.yaw = rng.Uniform() - 0.5;
    actor.speed = 10 * rng.Uniform();
    actor.velocity = {actor.speed, -0.0, 0.0};
    f.actors.push_back(actor);
  }
  for (int id : {0, 1, -1}) {
    AgentFrame agent;
    agent.id = id;
    agent.kind = id < 0 ? sim::AgentKind::kRsu : sim::AgentKind::kVehicle;
    agent.actor_uid = id < 0 ? -1 : id;
    agent.lidar.position = {rng.Uniform(), rng.Uniform(), 1.9};
    agent.lidar.yaw = rng.Uniform() * 3;
    agent.vehicle = agent.lidar;
    agent.speed = rng.Uniform();
    lidar::PointCloud& c = agent.cloud;
    c.sensor = id < 0 ? "vls128" : "hdl64";
    c.rings = 64;
    c.columns = 2048;
    c.stamp = f.time;
    c.pose = agent.lidar;
    const float specials[] = {-0.0f, std::numeric_limits<float>::denorm_min(), 3.4e38f, -1e-30f};
    for (int i = 0; i < points; ++i) {
      const float v = i < 4 ? specials[i] : static_cast<float>(200 * rng.Uniform() - 100);
      c.Add(v, -v, static_cast<float>(rng.Uniform()), static_cast<float>(rng.Uniform()), 0, 0.f,
            static_cast<std::int32_t>(rng.Next() % 7) - 3);
    }
    f.agents.push_back(std::move(agent));
  }
  return f;
}

// Episodes of made-up frames (ticks 0, 5, 10 with the tick before each as history), counting how
// often each seed's episode is made.
class MadeUpEpisodes {
 public:
  SourceMaker maker() {
    return [this](const TrainingEpisode& ep) -> std::unique_ptr<FrameSource> {
      ++made_[ep.seed];
      return std::make_unique<List>(ep.seed);
    };
  }
  int made(std::int64_t seed) { return made_[seed]; }

 private:
  class List : public FrameSource {
   public:
    explicit List(std::int64_t seed) {
      for (std::int64_t t : {0, 4, 5, 9, 10}) {
        frames_.push_back(MadeUpFrame(t, t % 5 != 0, static_cast<std::uint64_t>(seed * 100 + t)));
      }
    }
    std::optional<CooperativeFrame> Next() override {
      if (next_ == frames_.size()) return std::nullopt;
      return frames_[next_++];
    }
    std::int64_t size() const override { return 3; }
    std::string Describe() const override { return "made up"; }

   private:
    std::vector<CooperativeFrame> frames_;
    std::size_t next_ = 0;
  };
  std::map<std::int64_t, int> made_;
};

}  // namespace codiff::pipeline
