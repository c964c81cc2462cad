#include "pipeline/fusion/intermediate.h"

#include <algorithm>
#include <limits>
#include <sstream>

#include "pipeline/calib/se2.h"
#include "pipeline/detector/network.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/fusion/feature_map_impl.h"
#include "pipeline/fusion/warp.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"

namespace codiff::pipeline::fusion {

std::int64_t FeatureMap::channels() const { return empty() ? 0 : impl_->carried().size(0); }

std::int64_t FeatureMap::bits() const { return empty() ? 0 : impl_->carried().numel() * 32; }

bool FeatureMap::is_latent() const { return !empty() && impl_->latent.defined(); }

bool FeatureMap::has_scales() const { return !empty() && !impl_->scales.empty(); }

std::int64_t FeatureMap::scale_bits() const {
  std::int64_t n = 0;
  if (!empty()) {
    for (const torch::Tensor& s : impl_->scales) n += s.numel() * 32;
  }
  return n;
}

namespace {

constexpr double kMaxLatent = 1e4;  ///< |z| a received latent may reach (CheckReceivedMap)

FeatureMap MapOf(const DetectorConfig& config, const DetectorSample& sample,
                 const net::HeadOutput& out, bool scales) {
  auto impl = std::make_shared<FeatureMap::Impl>();
  impl->features = out.features[0].contiguous();
  impl->observed = ObservedCells(config, sample.x, sample.y, sample.z);
  if (scales) {
    for (const torch::Tensor& s : out.scales) impl->scales.push_back(s[0].contiguous());
  }
  return FeatureMap(std::move(impl));
}

}  // namespace

FeatureMap EncodeAgent(const Detector& detector, const DetectorSample& sample, bool scales) {
  torch::NoGradGuard no_grad;
  // In eval mode under NoGradGuard the forward pass changes nothing (frozen batch norm).
  const std::optional<net::HeadOutput> out = net::Forward(detector, sample);
  return out ? MapOf(detector.config(), sample, *out, scales) : FeatureMap();
}

EncodedAgent EncodeAndDetect(const Detector& detector, const DetectorSample& sample, bool scales) {
  torch::NoGradGuard no_grad;
  const std::optional<net::HeadOutput> out = net::Forward(detector, sample);
  if (!out) return {};
  return {MapOf(detector.config(), sample, *out, scales),
          net::DecodeDetections(detector.config(), *out)};
}

FeatureMap WithNonFiniteCells(const FeatureMap& map) {
  if (map.empty()) return map;
  auto poison = [](const torch::Tensor& t) {
    torch::Tensor p = t.clone();
    p.view({p.size(0), -1})
        .index({torch::indexing::Slice(), torch::indexing::Slice(0, torch::indexing::None, 2)})
        .fill_(std::numeric_limits<float>::quiet_NaN());
    return p;
  };
  auto impl = std::make_shared<FeatureMap::Impl>();
  if (map.is_latent()) {
    impl->latent = poison(map.impl()->latent);
  } else {
    impl->features = poison(map.impl()->features);
  }
  for (const torch::Tensor& s : map.impl()->scales) impl->scales.push_back(poison(s));
  impl->observed = map.impl()->observed;
  return FeatureMap(std::move(impl));
}

FeatureMap MoveObjects(const FeatureMap& map, const std::vector<ObjectMotion>& motions,
                       const DetectorConfig& config, bool with_scales, double margin_m) {
  if (map.empty() || (motions.empty() && with_scales)) return map;
  // Each scale on a grid of the same extent with its own cell count.
  const auto move = [&](const torch::Tensor& t) {
    FeatureGrid grid = FeatureGrid::OfDetector(config);
    grid.ny = t.size(1), grid.nx = t.size(2);
    return MoveObjectCells(t, motions, grid, margin_m);
  };
  auto impl = std::make_shared<FeatureMap::Impl>();
  // A latent's cells are on the map's grid as well: they move alike.
  (map.is_latent() ? impl->latent : impl->features) = move(map.impl()->carried());
  if (with_scales) {
    for (const torch::Tensor& s : map.impl()->scales) impl->scales.push_back(move(s));
  }
  // A moved object's cells count as seen where the sender saw them (approximation at the
  // object's edge: the mask is widened by kObservedMargin cells).
  impl->observed = map.impl()->observed;
  return FeatureMap(std::move(impl));
}

std::string CheckReceivedMap(const FeatureMap& received, const FeatureMap& ego,
                             std::int64_t latent_channels) {
  if (received.empty() || ego.empty()) return "";
  if (ego.is_latent()) throw MakeError("intermediate fusion: the ego's own map is a latent");
  if (received.is_latent() != (latent_channels > 0)) {
    return received.is_latent() ? "a latent where a feature map was expected"
                                : "a feature map where a latent was expected";
  }
  const torch::Tensor& own = ego.impl()->features;
  if (const torch::Tensor& o = received.impl()->observed; o.defined()) {
    if (o.dim() != 3 || o.size(0) != 1 || o.size(1) != own.size(1) || o.size(2) != own.size(2)) {
      std::ostringstream text;
      text << "observation mask of shape " << o.sizes() << ", expected [1, " << own.size(1) << ", "
           << own.size(2) << "]";
      return text.str();
    }
    if (!((o == 0) | (o == 1)).all().item<bool>()) return "observation mask not of 0s and 1s";
  }
  if (received.is_latent()) {
    const torch::Tensor& z = received.impl()->latent;
    if (z.dim() != 3 || z.size(0) != latent_channels || z.size(1) != own.size(1) ||
        z.size(2) != own.size(2)) {
      std::ostringstream text;
      text << "latent of shape " << z.sizes() << ", expected [" << latent_channels << ", "
           << own.size(1) << ", " << own.size(2) << "]";
      return text.str();
    }
    if (!torch::isfinite(z).all().item<bool>()) return "latent with non-finite values";
    // The codec's latents come out of a batch norm without scale or shift, near N(0, 1): one
    // far beyond that would decode to infinities (a finite attack on the fusion).
    if (z.abs().max().item<double>() > kMaxLatent) {
      return "latent with values beyond +-" + std::to_string(static_cast<int>(kMaxLatent)) +
             " (the codec's latents are near N(0, 1))";
    }
    return "";
  }
  // The neck's map, then every scale the ego's map keeps.
  std::vector<torch::Tensor> r{received.impl()->features}, e{own};
  r.insert(r.end(), received.impl()->scales.begin(), received.impl()->scales.end());
  e.insert(e.end(), ego.impl()->scales.begin(), ego.impl()->scales.end());
  for (std::size_t i = 0; i < std::min(r.size(), e.size()); ++i) {
    if (r[i].sizes() != e[i].sizes()) {
      std::ostringstream text;
      text << "feature map of shape " << r[i].sizes() << ", expected " << e[i].sizes();
      if (i > 0) text << " (scale " << i - 1 << ")";
      return text.str();
    }
  }
  // Scales the ego's map does not keep are not read.
  if (e.size() > 1 && r.size() != e.size()) {
    return "feature map with " + std::to_string(r.size() - 1) + " scales, expected " +
           std::to_string(e.size() - 1);
  }
  r.resize(std::min(r.size(), e.size()));
  for (const torch::Tensor& t : r) {
    if (!torch::isfinite(t).all().item<bool>()) return "feature map with non-finite values";
  }
  return "";
}

namespace {

// The TCM's layers of `detector`, whose run-time settings `who` changes. @throws codiff::Error
// for weights without them.
tcm::TcmLayers RequireTcm(const Detector& detector, const char* who) {
  tcm::TcmLayers layers = LayersOf(detector).tcm;
  if (!layers) {
    throw MakeError(who, ": weights trained for '", detector.config().trained_for,
                    "' have no TCM (codiff train tcm)");
  }
  return layers;
}

}  // namespace

void SetTcmSampling(Detector* detector, const std::string& sampler, int steps, int start_step) {
  tcm::TcmLayers layers = RequireTcm(*detector, "TCM sampling");
  tcm::TcmConfig c = layers->config();
  if (!sampler.empty()) c.sampler = sampler;
  if (steps >= 0) c.sampling_steps = steps;
  if (start_step >= 0) c.start_step = start_step;
  layers->SetSampling(c);
}

void SetTcmBase(Detector* detector, const std::string& base) {
  tcm::TcmLayers layers = RequireTcm(*detector, "TCM base");
  if (base.empty()) return;
  tcm::TcmConfig c = layers->config();
  c.base = base;
  layers->SetSampling(c);
}

FeatureMap LatentMessage(const Detector& detector, const FeatureMap& map) {
  const tcm::TcmLayers layers = LayersOf(detector).tcm;
  if (!layers) {
    throw MakeError("latent message: weights trained for '", detector.config().trained_for,
                    "' have no TCM codec (codiff train tcm)");
  }
  if (map.empty()) return map;
  if (map.is_latent()) return map;
  torch::NoGradGuard no_grad;
  auto impl = std::make_shared<FeatureMap::Impl>();
  impl->latent = layers->codec()->Encode(map.impl()->features.unsqueeze(0))[0];
  impl->observed = map.impl()->observed;
  return FeatureMap(std::move(impl));
}

std::string DescribeTcmSampling(const Detector& detector) {
  const tcm::TcmLayers layers = LayersOf(detector).tcm;
  if (!layers) return "";
  const tcm::TcmConfig& c = layers->config();
  const std::string steps =
      std::to_string(c.sampling_steps) + " step" + (c.sampling_steps == 1 ? "" : "s");
  const std::string process =
      c.process == "regressor" ? std::string("regressor (one call from E(base))")
      : c.process == "bridge"
          ? "bridge " + steps + " from E(base), eta " + config::FormatDouble(c.bridge_noise)
          : c.sampler + " " + steps + " from t_start " + std::to_string(c.start_step) + " of " +
                std::to_string(c.timesteps) + " (" + c.schedule + ")";
  return process + ", " + c.decode + " decode, base " + c.base;
}

std::int64_t TcmFallbacks(const Detector& detector) {
  const tcm::TcmLayers layers = LayersOf(detector).tcm;
  return layers ? layers->fallbacks() : 0;
}

const std::vector<std::string>& IntermediateMethods() {
  static const std::vector<std::string> kMethods = [] {
    std::vector<std::string> names;
    for (const FeatureMethod& m : FeatureMethods()) names.push_back(m.name);
    return names;
  }();
  return kMethods;
}

std::vector<FeatureMethodListing> FeatureMethodListings() {
  std::vector<FeatureMethodListing> listings;
  for (const FeatureMethod& m : FeatureMethods()) {
    listings.push_back({m.name, m.summary, m.layers != FeatureMethod::Layers::kNone, m.weights_of,
                        m.compensates_motion});
  }
  return listings;
}

std::int64_t MessageBits(const std::string& method, const FeatureMap& map) {
  const std::int64_t bits = FusesScales(method) ? map.scale_bits() : map.bits();
  // The TCM's messages carry the sender's observation mask, a bit per cell (tcm.base).
  const bool mask = UsesTcm(method) && !map.empty() && map.impl()->observed.defined();
  return bits + (mask ? map.impl()->observed.numel() : 0);
}

std::int64_t WarpedMaps::senders() const { return empty() ? 0 : impl_->senders.size(0); }

namespace {

// The agents a fusion takes, the ego first, then each received map that CheckReceivedMap accepts
// (`refused` as IntermediateFusion fills it), warped into the ego's grid with the pose the ego
// places it with: the one place run-time fusion warps maps. `scales`: every backbone scale, not
// the neck's map; `codec`: the TCM codec that decodes received latents (null: maps expected).
LevelAgents WarpAgents(const Detector& detector, const PlacedMap& placed_ego,
                       const std::vector<PlacedMap>& others, bool scales,
                       const tcm::LatentCodec& codec, std::vector<std::string>* refused) {
  const FeatureMap& ego = *placed_ego.map;
  const calib::Pose2d world_ego = calib::FromPlanarPose(placed_ego.pose);
  auto levels_of = [scales](const FeatureMap& m) {
    return scales ? m.impl()->scales : std::vector<torch::Tensor>{m.impl()->features};
  };
  const std::int64_t latent_channels = codec ? codec->latent() : 0;
  LevelAgents agents(detector.config(), levels_of(ego), placed_ego.infrastructure,
                     ego.impl()->observed);
  for (std::size_t k = 0; k < others.size(); ++k) {
    const PlacedMap& placed = others[k];
    if (placed.map == nullptr || placed.map->empty()) continue;
    if (std::string reason = CheckReceivedMap(*placed.map, ego, latent_channels); !reason.empty()) {
      if (refused != nullptr) (*refused)[k] = std::move(reason);
      continue;
    }
    // G_j and L_j share x, y and heading: the planar relative pose of the LiDAR frames.
    const calib::Pose2d X_e_s = calib::Between(world_ego, calib::FromPlanarPose(placed.pose));
    const torch::Tensor& observed = placed.map->impl()->observed;
    const bool unchecked = !placed.pose_confirmed;
    if (placed.map->is_latent()) {
      agents.AddLatent(placed.map->impl()->latent, codec, X_e_s, placed.infrastructure,
                       placed.delay_s, observed, unchecked);
    } else {
      agents.Add(levels_of(*placed.map), X_e_s, placed.infrastructure, placed.delay_s, observed,
                 unchecked);
    }
  }
  return agents;
}

// The heads over a fused map [C, ny, nx] of the neck's grid: boxes in G.
std::vector<Detection> Decode(const Detector& detector, const torch::Tensor& fused) {
  return net::DecodeDetections(detector.config(), net::Heads(detector, fused.unsqueeze(0)));
}

}  // namespace

WarpedMaps WarpMaps(const Detector& detector, const PlacedMap& ego,
                    const std::vector<PlacedMap>& others, std::vector<std::string>* refused) {
  if (ego.map == nullptr) throw MakeError("warping maps: no ego map");
  if (refused != nullptr) refused->assign(others.size(), "");
  if (ego.map->empty()) return {};
  torch::NoGradGuard no_grad;
  const LevelAgents agents = WarpAgents(detector, ego, others, false, nullptr, refused);
  const std::vector<AgentMap>& level = agents.levels()[0];
  const torch::Tensor& own = level[0].features;
  auto impl = std::make_shared<WarpedMaps::Impl>();
  impl->ego = own.unsqueeze(0);
  std::vector<torch::Tensor> maps, masks;
  std::vector<float> ages;
  for (std::size_t j = 1; j < level.size(); ++j) {
    maps.push_back(level[j].features), masks.push_back(level[j].mask);
    ages.push_back(static_cast<float>(level[j].delay_s));
  }
  const auto k = static_cast<std::int64_t>(ages.size());
  impl->senders = k == 0 ? torch::empty({0, own.size(0), own.size(1), own.size(2)}, own.options())
                         : torch::stack(maps);
  impl->masks =
      k == 0 ? torch::empty({0, 1, own.size(1), own.size(2)}, own.options()) : torch::stack(masks);
  impl->ages = torch::tensor(ages, torch::kFloat32).view({k});
  return WarpedMaps(std::move(impl));
}

std::vector<Detection> DecodeFusedMap(const Detector& detector, const FeatureMap& fused) {
  if (fused.empty() || fused.is_latent()) throw MakeError("decoding a fused map: no map");
  const torch::Tensor& f = fused.impl()->features;
  const DetectorConfig& c = detector.config();
  if (f.dim() != 3 || f.size(1) != c.head_ny() || f.size(2) != c.head_nx()) {
    throw MakeError("decoding a fused map: shape ", f.sizes(), ", expected [C, ", c.head_ny(), ", ",
                    c.head_nx(), "]");
  }
  torch::NoGradGuard no_grad;
  return Decode(detector, f);
}

std::vector<Detection> IntermediateFusion(const Detector& detector, const std::string& method,
                                          const PlacedMap& placed_ego,
                                          const std::vector<PlacedMap>& others,
                                          std::vector<std::string>* refused) {
  const MethodLayers layers = LayersOf(detector);
  CheckMethod("intermediate fusion", method, layers);
  if (placed_ego.map == nullptr) throw MakeError("intermediate fusion: no ego map");
  if (refused != nullptr) refused->assign(others.size(), "");
  torch::NoGradGuard no_grad;
  const FeatureMap& ego = *placed_ego.map;
  if (ego.empty()) return {};
  // The neck's map, or with a multi-scale method each of Encode()'s maps on its own grid (block
  // i at 2^i head cells per cell).
  const bool scales = FusesScales(method);
  if (scales && ego.impl()->scales.empty()) {
    throw MakeError("intermediate fusion: ", method,
                    " fuses every scale and the ego's map has none (EncodeAgent's scales)");
  }
  const LevelAgents agents =
      WarpAgents(detector, placed_ego, others, scales,
                 SendsLatent(method) ? layers.tcm->codec() : nullptr, refused);
  if (!scales) return Decode(detector, FuseAgents(method, agents.levels()[0], layers));
  std::vector<torch::Tensor> batched;
  for (const torch::Tensor& s : FuseAgentScales(method, agents.levels(), layers)) {
    batched.push_back(s.unsqueeze(0));
  }
  return Decode(detector, net::Neck(detector, batched)[0]);
}

}  // namespace codiff::pipeline::fusion
