#include "pipeline/calib/aligner.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "pipeline/calib/aligner_common.h"
#include "pipeline/calib/se2.h"
#include "sim/base/error.h"
#include "sim/base/stopwatch.h"

namespace codiff::pipeline::calib {

const char* FallbackName(Fallback fallback) {
  switch (fallback) {
    case Fallback::kNone:
      return "none";
    case Fallback::kInvalidMessage:
      return "invalid_message";
    case Fallback::kTooFewMatches:
      return "too_few_matches";
    case Fallback::kDegenerateGeometry:
      return "degenerate_geometry";
    case Fallback::kSolverFailure:
      return "solver_failure";
    case Fallback::kImplausibleCorrection:
      return "implausible_correction";
  }
  return "unknown";
}

sim::PlanarPose CarryToNow(const sim::PlanarPose& calibrated_at_d,
                           const sim::PlanarPose& ego_believed_d,
                           const sim::PlanarPose& ego_believed_t, const sim::PlanarPose& ego_true_d,
                           const sim::PlanarPose& ego_true_t) {
  const Pose2d odometry = Between(FromPlanarPose(ego_true_t), FromPlanarPose(ego_true_d));
  const Pose2d seen_at_d = Between(FromPlanarPose(ego_believed_d), FromPlanarPose(calibrated_at_d));
  return ToPlanarPose(Compose(FromPlanarPose(ego_believed_t), Compose(odometry, seen_at_d)),
                      calibrated_at_d.position.z());
}

bool Calibrated(const Aligner& aligner, const AgentCalibration& calibration) {
  return Matches(aligner.kind()) && calibration.fallback == Fallback::kNone;
}

sim::PlanarPose PoseNow(const Aligner& aligner, const AgentCalibration& calibration,
                        const sim::PlanarPose& ego_believed_d,
                        const sim::PlanarPose& ego_believed_t, const sim::PlanarPose& ego_true_d,
                        const sim::PlanarPose& ego_true_t) {
  if (!Calibrated(aligner, calibration)) return calibration.corrected;  // = received
  return CarryToNow(calibration.corrected, ego_believed_d, ego_believed_t, ego_true_d, ego_true_t);
}

int CalibrationResult::CountFallbacks(Fallback fallback) const {
  int count = 0;
  for (std::size_t j = 1; j < agents.size(); ++j) count += agents[j].fallback == fallback;
  return count;
}

const AgentCalibration& CalibrationResult::Of(int agent_id) const {
  for (const AgentCalibration& a : agents) {
    if (a.agent_id == agent_id) return a;
  }
  std::fprintf(stderr, "codiff: internal error: no calibration of agent %d\n", agent_id);
  std::abort();
}

namespace {

void RequirePositive(const std::string& source, const char* field, double value) {
  if (!(value > 0.0) || !std::isfinite(value)) {
    throw MakeError(source, ": calibration field '", field, "' must be positive and finite, got ",
                    value);
  }
}

// Throws "<source>: calibration field '<field>' must be a | b, got 'x'" unless `value` is one of
// `names`.
void RequireOneOf(const std::string& source, const char* field, const std::string& value,
                  const std::vector<std::string>& names) {
  if (std::find(names.begin(), names.end(), value) != names.end()) return;
  std::string listed;
  for (const std::string& n : names) listed += (listed.empty() ? "" : " | ") + n;
  throw MakeError(source, ": calibration field '", field, "' must be ", listed, ", got '", value,
                  "'");
}

}  // namespace

const std::vector<std::string>& EdgeSimilarityNames() {
  static const std::vector<std::string> kNames{"vector", "pose"};
  return kNames;
}

const std::vector<std::string>& SimilarityNames() {
  static const std::vector<std::string> kNames{"both", "edge", "distance", "nearest"};
  return kNames;
}

void CalibrationConfig::Validate(const std::string& source) const {
  RequirePositive(source, "tau2", tau2);
  RequirePositive(source, "robust_scale", robust_scale);
  RequirePositive(source, "max_correction_m", max_correction_m);
  RequirePositive(source, "max_correction_deg", max_correction_deg);
  RequirePositive(source, "prior_sigma_t", prior_sigma_t);
  RequirePositive(source, "prior_sigma_r_deg", prior_sigma_r_deg);
  RequirePositive(source, "coalign_cluster_radius", coalign_cluster_radius);
  RequirePositive(source, "max_abs_coordinate", max_abs_coordinate);
  if (!std::isfinite(tau1) || tau1 < 0.0) {
    throw MakeError(source, ": calibration field 'tau1' must be finite and >= 0, got ", tau1);
  }
  if (!std::isfinite(lambda) || lambda < 0.0) {
    throw MakeError(source, ": calibration field 'lambda' must be finite and >= 0, got ", lambda);
  }
  RequireOneOf(source, "edge_similarity", edge_similarity, EdgeSimilarityNames());
  RequireOneOf(source, "similarity", similarity, SimilarityNames());
  if (!std::isfinite(min_spread_m) || min_spread_m < 0.0) {
    throw MakeError(source, ": calibration field 'min_spread_m' must be finite and >= 0, got ",
                    min_spread_m);
  }
  if (rematch_rounds < 0 || rematch_rounds > 100) {
    throw MakeError(source, ": calibration field 'rematch_rounds' must be in [0, 100], got ",
                    rematch_rounds);
  }
  if (max_iterations < 1 || max_iterations > 1000) {
    throw MakeError(source, ": calibration field 'max_iterations' must be in [1, 1000], got ",
                    max_iterations);
  }
  if (min_matches < 1) {
    throw MakeError(source, ": calibration field 'min_matches' must be >= 1, got ", min_matches);
  }
}

Aligner::~Aligner() = default;

namespace {

// Returns the received poses (invalid messages are still reported as such).
class NoneAligner final : public Aligner {
 public:
  explicit NoneAligner(const CalibrationConfig& config) : config_(config) {}
  AlignerKind kind() const override { return AlignerKind::kNone; }
  CalibrationResult Calibrate(const std::vector<AgentMessage>& messages) const override {
    const Stopwatch watch;
    CalibrationResult result = StartResult(messages, config_);
    result.solver_report = "no calibration";
    result.milliseconds = watch.Milliseconds();
    return result;
  }

 private:
  CalibrationConfig config_;
};

}  // namespace

std::unique_ptr<Aligner> MakeAligner(AlignerKind kind, const CalibrationConfig& config) {
  config.Validate(std::string("aligner '") + config::NameOf(kind) + "'");
  switch (kind) {
    case AlignerKind::kNone:
      return std::make_unique<NoneAligner>(config);
    case AlignerKind::kPcm:
      return MakePcmAligner(config);
    case AlignerKind::kCoAlign:
      return MakeCoAlignAligner(config);
    case AlignerKind::kRoCo:
      return MakeRoCoAligner(config);
  }
  throw MakeError("aligner: unknown kind ", static_cast<int>(kind));
}

}  // namespace codiff::pipeline::calib
