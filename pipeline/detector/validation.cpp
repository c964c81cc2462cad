#include "pipeline/detector/validation.h"

#include <chrono>

#include "pipeline/ground_truth.h"

namespace codiff::pipeline {

EvalFrame SingleAgentEvalFrame(const CooperativeFrame& frame, std::size_t agent,
                               const std::vector<Detection>& detections,
                               const sim::EvaluationConfig& truth, int min_points, std::string id) {
  EvalFrame eval;
  eval.id = std::move(id);
  for (const Detection& d : detections) eval.detections.push_back({d.box, d.score});
  for (const GroundTruthBox& g : GroundTruth(frame, agent, truth)) {
    if (g.points_per_agent[agent] == 0) continue;  // unseen: not part of single-agent scoring
    GtBox box;
    box.box = {g.center, g.size, g.yaw};
    box.visible = g.points_per_agent[agent] >= min_points;
    box.cls = sim::ActorClassName(g.cls);
    eval.ground_truth.push_back(box);
  }
  return eval;
}

EvalOptions SingleAgentEvalOptions(const GridConfig& grid) {
  EvalOptions options;
  options.invisible = "ignore";
  options.range = GridEvalRange(grid);
  return options;
}

ValidationScore ScoreFrames(const std::vector<EvalFrame>& frames, const EvalOptions& options,
                            std::chrono::steady_clock::time_point start) {
  ValidationScore score;
  const EvalResult result = Evaluate(frames, options);
  score.ap50 = result.Ap(0.5);
  score.ap70 = result.Ap(0.7);
  score.frames = static_cast<std::int64_t>(frames.size());
  for (const EvalFrame& f : frames) {
    for (const GtBox& g : f.ground_truth) score.boxes += g.visible;
  }
  score.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return score;
}

ValidationScore ValidateDetector(const Detector& detector, FrameSource* source, int min_points) {
  const auto start = std::chrono::steady_clock::now();
  sim::EvaluationConfig truth;
  truth.range = GridTruthRange(detector.config().grid);
  std::vector<EvalFrame> frames;
  while (std::optional<CooperativeFrame> frame = source->Next()) {
    if (frame->history_only) continue;
    for (std::size_t a = 0; a < frame->agents.size(); ++a) {
      const AgentFrame& agent = frame->agents[a];
      frames.push_back(SingleAgentEvalFrame(
          *frame, a, detector.DetectInLidarFrame(agent.cloud, SensorHeight(agent)), truth,
          min_points,
          std::to_string(frames.size()) + ":" + std::to_string(frame->tick) + "/" +
              std::to_string(agent.id)));
    }
  }
  return ScoreFrames(frames, SingleAgentEvalOptions(detector.config().grid), start);
}

}  // namespace codiff::pipeline
