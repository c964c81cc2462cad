// The paper's PCM (§3.2): star-graph similarity + Kuhn–Munkres matching to the ego, agent by
// agent, then one agent–object pose graph over all agents.

#include "pipeline/calib/aligner_common.h"

namespace codiff::pipeline::calib {
namespace {

Similarity SimilarityTerms(const std::string& name) {
  if (name == "edge") return Similarity::kEdge;
  if (name == "distance") return Similarity::kDistance;
  if (name == "nearest") return Similarity::kNearest;
  return Similarity::kBoth;
}

class PcmAligner final : public Aligner {
 public:
  explicit PcmAligner(const CalibrationConfig& config) : config_(config) {}
  AlignerKind kind() const override { return AlignerKind::kPcm; }

  CalibrationResult Calibrate(const std::vector<AgentMessage>& messages) const override {
    const BoxGraphConfig graph_config{
        config_.tau1, config_.lambda, config_.tau2,
        config_.edge_similarity == "pose" ? EdgeForm::kPose : EdgeForm::kVector,
        SimilarityTerms(config_.similarity)};
    return MatchAndSolve(
        messages, config_,
        [&](const std::vector<Pose2d>& ego_boxes_e, const std::vector<Pose2d>& agent_boxes_e) {
          return MatchBoxGraphs(ego_boxes_e, agent_boxes_e, graph_config);
        });
  }

 private:
  CalibrationConfig config_;
};

}  // namespace

std::unique_ptr<Aligner> MakePcmAligner(const CalibrationConfig& config) {
  return std::make_unique<PcmAligner>(config);
}

}  // namespace codiff::pipeline::calib
