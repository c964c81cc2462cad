// codiff dataset <scenario_dir> [--ego K]
// Loads an OPV2V / V2XSet scenario folder (codiff's or a real download) back into cooperative
// frames and prints what is in it: agents, points, boxes, and the ground truth of one ego.
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "pipeline/ground_truth.h"
#include "pipeline/opv2v.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "tools/commands.h"

namespace codiff::tools {

namespace {

struct DatasetFlags {
  std::string dir;
  int ego = 0;
  std::string gt_out;
};

void RunDataset(const DatasetFlags& flags) {
  const std::vector<pipeline::CooperativeFrame> frames = pipeline::ReadOpv2vScenario(flags.dir);
  std::size_t points = 0, actors = 0, gt = 0, visible = 0;
  nlohmann::ordered_json gt_frames = nlohmann::ordered_json::array();
  for (const pipeline::CooperativeFrame& frame : frames) {
    actors += frame.actors.size();
    std::size_t ego_index = frame.agents.size();
    for (std::size_t i = 0; i < frame.agents.size(); ++i) {
      points += frame.agents[i].cloud.size();
      if (frame.agents[i].id == flags.ego) ego_index = i;
    }
    if (ego_index == frame.agents.size()) {
      throw MakeError("--ego ", flags.ego, ": no such agent in frame ", frame.tick);
    }
    nlohmann::ordered_json boxes = nlohmann::ordered_json::array();
    for (const auto& box : pipeline::GroundTruth(frame, ego_index, sim::EvaluationConfig{})) {
      ++gt;
      visible += box.visible ? 1 : 0;
      boxes.push_back({{"center", {box.center.x(), box.center.y(), box.center.z()}},
                       {"size", {box.size.x(), box.size.y(), box.size.z()}},
                       {"yaw", box.yaw},
                       {"visible", box.visible},
                       {"ego_points", box.points_per_agent.at(ego_index)},
                       {"uid", box.uid}});
    }
    char id[32];
    std::snprintf(id, sizeof(id), "%06lld", static_cast<long long>(frame.tick));
    gt_frames.push_back({{"id", id}, {"boxes", std::move(boxes)}});
  }
  const std::size_t n = frames.size();
  std::printf("%s\n", flags.dir.c_str());
  std::printf("frames %zu  agents %zu  (ticks %lld..%lld)\n", n,
              n ? frames.front().agents.size() : 0,
              n ? static_cast<long long>(frames.front().tick) : 0LL,
              n ? static_cast<long long>(frames.back().tick) : 0LL);
  std::printf("points per agent-frame %.0f   actors per frame %.1f\n",
              n ? static_cast<double>(points) / (n * frames.front().agents.size()) : 0.0,
              n ? static_cast<double>(actors) / n : 0.0);
  std::printf("ego %d ground truth in OPV2V range: %.1f boxes per frame, %.1f visible\n", flags.ego,
              n ? static_cast<double>(gt) / n : 0.0, n ? static_cast<double>(visible) / n : 0.0);
  if (!flags.gt_out.empty()) {
    nlohmann::ordered_json out = {{"frame", "ego " + std::to_string(flags.ego) + " LiDAR"},
                                  {"frames", std::move(gt_frames)}};
    WriteFileAtomically(flags.gt_out, out.dump(1) + "\n");
    std::printf("wrote %s (the ground truth `codiff eval --gt` reads)\n", flags.gt_out.c_str());
  }
}

}  // namespace

void AddDatasetCommand(CLI::App* app) {
  auto flags = std::make_shared<DatasetFlags>();
  CLI::App* cmd =
      app->add_subcommand("dataset", "Load an OPV2V-format scenario folder and summarise it");
  cmd->add_option("dir", flags->dir, "<root>/<split>/<scenario> folder")->required();
  cmd->add_option("--ego", flags->ego, "agent whose ground truth to count (default 0)");
  cmd->add_option("--gt-out", flags->gt_out, "write that ego's ground truth as eval JSON");
  cmd->callback([flags] { RunDataset(*flags); });
}

}  // namespace codiff::tools
