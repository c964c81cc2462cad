#include "pipeline/fusion/intermediate.h"

#include <algorithm>
#include <limits>
#include <sstream>

#include "pipeline/calib/se2.h"
#include "pipeline/detector/network.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/fusion/feature_map_impl.h"
#include "pipeline/fusion/warp.h"
#include "sim/error.h"

namespace codiff::pipeline::fusion {

std::int64_t FeatureMap::channels() const { return empty() ? 0 : impl_->features.size(0); }

std::int64_t FeatureMap::bits() const { return empty() ? 0 : impl_->features.numel() * 32; }

namespace {

FeatureMap MapOf(const detail::HeadOutput& out) {
  auto impl = std::make_shared<FeatureMap::Impl>();
  impl->features = out.features[0].contiguous();
  return FeatureMap(std::move(impl));
}

}  // namespace

FeatureMap EncodeAgent(const Detector& detector, const DetectorSample& sample) {
  torch::NoGradGuard no_grad;
  // In eval mode under NoGradGuard the forward pass changes nothing (frozen batch norm).
  const std::optional<detail::HeadOutput> out = detail::Forward(detector.state(), sample);
  return out ? MapOf(*out) : FeatureMap();
}

EncodedAgent EncodeAndDetect(const Detector& detector, const DetectorSample& sample) {
  torch::NoGradGuard no_grad;
  const std::optional<detail::HeadOutput> out = detail::Forward(detector.state(), sample);
  if (!out) return {};
  return {MapOf(*out), detail::DecodeDetections(detector.config(), *out)};
}

FeatureMap WithNonFiniteCells(const FeatureMap& map) {
  if (map.empty()) return map;
  auto impl = std::make_shared<FeatureMap::Impl>();
  impl->features = map.impl()->features.clone();
  impl->features.view({impl->features.size(0), -1})
      .index({torch::indexing::Slice(), torch::indexing::Slice(0, torch::indexing::None, 2)})
      .fill_(std::numeric_limits<float>::quiet_NaN());
  return FeatureMap(std::move(impl));
}

std::string CheckReceivedMap(const FeatureMap& received, const FeatureMap& ego) {
  if (received.empty() || ego.empty()) return "";
  const torch::Tensor& r = received.impl()->features;
  const torch::Tensor& e = ego.impl()->features;
  if (r.sizes() != e.sizes()) {
    std::ostringstream text;
    text << "feature map of shape " << r.sizes() << ", expected " << e.sizes();
    return text.str();
  }
  if (!torch::isfinite(r).all().item<bool>()) return "feature map with non-finite values";
  return "";
}

const std::vector<std::string>& IntermediateMethods() {
  static const std::vector<std::string> kMethods{"fcooper", "attfuse", "v2vnet", "v2xvit"};
  return kMethods;
}

std::vector<Detection> IntermediateFusion(const Detector& detector, const std::string& method,
                                          const PlacedMap& placed_ego,
                                          const std::vector<PlacedMap>& others,
                                          std::vector<std::string>* refused) {
  CheckMethod("intermediate fusion", method, *detector.state().net);
  if (placed_ego.map == nullptr) throw MakeError("intermediate fusion: no ego map");
  if (refused != nullptr) refused->assign(others.size(), "");
  torch::NoGradGuard no_grad;
  const FeatureMap& ego = *placed_ego.map;
  if (ego.empty()) return {};
  const FeatureGrid grid = FeatureGrid::OfDetector(detector.config());
  const calib::Pose2d world_ego = calib::FromPlanarPose(placed_ego.pose);
  std::vector<AgentMap> agents{
      {ego.impl()->features, torch::ones({1, grid.ny, grid.nx}), placed_ego.infrastructure, 0.0}};
  for (std::size_t k = 0; k < others.size(); ++k) {
    const PlacedMap& placed = others[k];
    if (placed.map == nullptr || placed.map->empty()) continue;
    if (std::string reason = CheckReceivedMap(*placed.map, ego); !reason.empty()) {
      if (refused != nullptr) (*refused)[k] = std::move(reason);
      continue;
    }
    // G_j and L_j share x, y and heading: the planar relative pose of the LiDAR frames.
    const calib::Pose2d X_e_s = calib::Between(world_ego, calib::FromPlanarPose(placed.pose));
    const WarpedFeatures w = WarpToEgo(placed.map->impl()->features, X_e_s, grid);
    agents.push_back({w.features, w.mask, placed.infrastructure, placed.delay_s});
  }
  const torch::Tensor fused = FuseAgents(method, agents, *detector.state().net);
  return detail::DecodeDetections(detector.config(),
                                  detector.state().net->Heads(fused.unsqueeze(0)));
}

}  // namespace codiff::pipeline::fusion
