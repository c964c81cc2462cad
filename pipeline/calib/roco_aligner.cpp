// RoCo-style aligner: as its public code does, every pair of boxes within τ2 (after moving the
// sender's boxes into the ego frame with the received pose) is a candidate, and the matching is
// a maximum-cardinality one that ignores how similar the pairs are; the pose graph and the checks
// are the PCM's.

#include <cmath>

#include "pipeline/calib/aligner_common.h"
#include "pipeline/calib/hungarian.h"

namespace codiff::pipeline::calib {
namespace {

// Weight-blind matching; the reported "similarity" of a pair is S_dis = exp(−dis).
BoxMatches MatchByCardinality(const std::vector<Pose2d>& ego_boxes_e,
                              const std::vector<Pose2d>& agent_boxes_e, double tau2) {
  const std::vector<int> match = MaximumCardinalityMatching(
      CandidateLists(ego_boxes_e, agent_boxes_e, tau2), static_cast<int>(agent_boxes_e.size()));
  BoxMatches matches;
  for (int p = 0; p < static_cast<int>(match.size()); ++p) {
    if (match[p] < 0) continue;
    matches.pairs.emplace_back(p, match[p]);
    matches.similarities.push_back(std::exp(-Distance(ego_boxes_e[p], agent_boxes_e[match[p]])));
  }
  return matches;
}

class RoCoAligner final : public Aligner {
 public:
  explicit RoCoAligner(const CalibrationConfig& config) : config_(config) {}
  AlignerKind kind() const override { return AlignerKind::kRoCo; }

  CalibrationResult Calibrate(const std::vector<AgentMessage>& messages) const override {
    return MatchAndSolve(
        messages, config_,
        [&](const std::vector<Pose2d>& ego_boxes_e, const std::vector<Pose2d>& agent_boxes_e) {
          return MatchByCardinality(ego_boxes_e, agent_boxes_e, config_.tau2);
        });
  }

 private:
  CalibrationConfig config_;
};

}  // namespace

std::unique_ptr<Aligner> MakeRoCoAligner(const CalibrationConfig& config) {
  return std::make_unique<RoCoAligner>(config);
}

}  // namespace codiff::pipeline::calib
