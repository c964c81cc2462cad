#include "pipeline/fusion/intermediate.h"

#include <algorithm>

#include "pipeline/calib/se2.h"
#include "pipeline/detector/network.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/fusion/feature_map_impl.h"
#include "pipeline/fusion/warp.h"
#include "sim/error.h"

namespace codiff::pipeline::fusion {

std::int64_t FeatureMap::channels() const { return empty() ? 0 : impl_->features.size(0); }

std::int64_t FeatureMap::bits() const { return empty() ? 0 : impl_->features.numel() * 32; }

FeatureMap EncodeAgent(const Detector& detector, const DetectorSample& sample) {
  torch::NoGradGuard no_grad;
  // In eval mode under NoGradGuard the forward pass changes nothing (frozen batch norm).
  const std::optional<detail::HeadOutput> out = detail::Forward(detector.state(), sample);
  if (!out) return {};
  auto impl = std::make_shared<FeatureMap::Impl>();
  impl->features = out->features[0].contiguous();
  return FeatureMap(std::move(impl));
}

const std::vector<std::string>& IntermediateMethods() {
  static const std::vector<std::string> kMethods{"fcooper", "attfuse"};
  return kMethods;
}

std::vector<Detection> IntermediateFusion(const Detector& detector, const std::string& method,
                                          const sim::PlanarPose& ego_pose, const FeatureMap& ego,
                                          const std::vector<PlacedMap>& others) {
  const auto& methods = IntermediateMethods();
  if (std::find(methods.begin(), methods.end(), method) == methods.end()) {
    throw MakeError("intermediate fusion: unknown method '", method, "' (fcooper | attfuse)");
  }
  if (ego.empty()) return {};
  torch::NoGradGuard no_grad;
  const FeatureGrid grid = FeatureGrid::OfDetector(detector.config());
  const calib::Pose2d world_ego = calib::FromPlanarPose(ego_pose);
  std::vector<AgentMap> agents{{ego.impl()->features, torch::ones({1, grid.ny, grid.nx})}};
  for (const PlacedMap& placed : others) {
    if (placed.map == nullptr || placed.map->empty()) continue;
    // G_j and L_j share x, y and heading: the planar relative pose of the LiDAR frames.
    const calib::Pose2d X_e_s = calib::Between(world_ego, calib::FromPlanarPose(placed.pose));
    const WarpedFeatures w = WarpToEgo(placed.map->impl()->features, X_e_s, grid);
    agents.push_back({w.features, w.mask});
  }
  const torch::Tensor fused = method == "fcooper" ? MaxFusion(agents) : AttentionFusion(agents);
  return detail::DecodeDetections(detector.config(),
                                  detector.state().net->Heads(fused.unsqueeze(0)));
}

}  // namespace codiff::pipeline::fusion
