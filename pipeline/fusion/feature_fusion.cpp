#include "pipeline/fusion/feature_fusion.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "pipeline/fusion/intermediate.h"
#include "sim/base/error.h"

namespace codiff::pipeline::fusion {

namespace {

// @throws codiff::Error if there is no agent or the shapes differ.
void CheckAgents(const std::vector<AgentMap>& agents) {
  if (agents.empty()) throw MakeError("feature fusion: no agent (the ego comes first)");
  const torch::Tensor& ego = agents.front().features;
  for (std::size_t i = 0; i < agents.size(); ++i) {
    const AgentMap& a = agents[i];
    if (a.features.sizes() != ego.sizes() || a.features.dim() != 3 || a.mask.dim() != 3 ||
        a.mask.size(0) != 1 || a.mask.size(1) != ego.size(1) || a.mask.size(2) != ego.size(2)) {
      throw MakeError("feature fusion: agent ", i, " has features ", a.features.sizes(),
                      " and mask ", a.mask.sizes(), "; expected ", ego.sizes(), " and [1, ",
                      ego.size(1), ", ", ego.size(2), "]");
    }
  }
}

}  // namespace

// Both fusions loop over the agents (a handful) rather than stacking them: a stacked
// [N, C, ny, nx] copy and reductions across its first dimension cost several times the
// arithmetic on this CPU.

torch::Tensor ObservedCells(const DetectorConfig& config, const std::vector<float>& x,
                            const std::vector<float>& y, const std::vector<float>& z) {
  const int nx = config.head_nx(), ny = config.head_ny();
  const double cell = config.head_cell();
  torch::Tensor hit = torch::zeros({1, 1, ny, nx});
  float* h = hit.data_ptr<float>();
  for (std::size_t i = 0; i < x.size() && i < y.size() && i < z.size(); ++i) {
    if (!(z[i] >= config.grid.z_min && z[i] <= config.grid.z_max)) continue;
    const double fx = std::floor((x[i] - config.grid.x_min) / cell);
    const double fy = std::floor((y[i] - config.grid.y_min) / cell);
    if (fx >= 0 && fx < nx && fy >= 0 && fy < ny) {
      h[static_cast<std::int64_t>(fy) * nx + static_cast<std::int64_t>(fx)] = 1.0f;
    }
  }
  return torch::max_pool2d(hit, 2 * kObservedMargin + 1, 1, kObservedMargin)[0];
}

namespace {

// A sender's ObservedCells in the ego's frame: warped as its map, a cell partly observed counted
// as observed, nothing outside the sender's grid.
torch::Tensor WarpObserved(const torch::Tensor& observed, const calib::Pose2d& X_e_s,
                           const FeatureGrid& grid) {
  if (!observed.defined()) return {};
  const WarpedFeatures w = WarpToEgo(observed, X_e_s, grid);
  return (w.features > 0.0f).to(torch::kFloat) * w.mask;
}

}  // namespace

LevelAgents::LevelAgents(const DetectorConfig& config, const std::vector<torch::Tensor>& ego,
                         bool infrastructure, const torch::Tensor& observed)
    : agents_(ego.size()) {
  for (std::size_t i = 0; i < ego.size(); ++i) {
    grids_.push_back(FeatureGrid::OfDetector(config, 1 << i));
    agents_[i].push_back({ego[i], torch::ones({1, grids_[i].ny, grids_[i].nx}, ego[i].options()),
                          infrastructure, 0.0});
  }
  if (!agents_.empty()) agents_[0][0].observed = observed;
}

void LevelAgents::Add(const std::vector<torch::Tensor>& maps, const calib::Pose2d& X_e_s,
                      bool infrastructure, double delay_s, const torch::Tensor& observed,
                      bool unchecked) {
  for (std::size_t i = 0; i < agents_.size(); ++i) {
    const WarpedFeatures w = WarpToEgo(maps.at(i), X_e_s, grids_[i]);
    agents_[i].push_back({w.features, w.mask, infrastructure, delay_s});
  }
  if (agents_.empty()) return;
  agents_[0].back().observed = WarpObserved(observed, X_e_s, grids_[0]);
  agents_[0].back().unchecked = unchecked;
}

void LevelAgents::AddLatent(const torch::Tensor& latent, tcm::LatentCodec codec,
                            const calib::Pose2d& X_e_s, bool infrastructure, double delay_s,
                            const torch::Tensor& observed, bool unchecked) {
  if (agents_.size() != 1) {
    throw MakeError("feature fusion: a latent message fills the neck's level only, not ",
                    agents_.size(), " levels");
  }
  const WarpedFeatures w = WarpToEgo(latent, X_e_s, grids_[0]);  // zero where it sees nothing
  const torch::Tensor decoded = codec->Decode(w.features.unsqueeze(0))[0] * w.mask;
  agents_[0].push_back({decoded, w.mask, infrastructure, delay_s, w.features,
                        WarpObserved(observed, X_e_s, grids_[0]), unchecked});
}

StackedAgents Stack(const std::vector<AgentMap>& agents) {
  CheckAgents(agents);
  StackedAgents s;
  std::vector<torch::Tensor> maps, masks;
  for (const AgentMap& a : agents) {
    maps.push_back(a.features), masks.push_back(a.mask);
    s.infrastructure.push_back(a.infrastructure), s.delay_s.push_back(a.delay_s);
  }
  s.maps = torch::stack(maps), s.masks = torch::stack(masks);
  return s;
}

torch::Tensor MaxFusion(const std::vector<AgentMap>& agents) {
  CheckAgents(agents);
  // Cells an agent does not see cannot win the maximum; the ego sees every cell.
  const torch::Tensor lowest =
      torch::full({}, -std::numeric_limits<float>::infinity(), agents[0].features.options());
  torch::Tensor fused = agents[0].features;
  for (std::size_t j = 1; j < agents.size(); ++j) {
    fused = torch::maximum(fused, torch::where(agents[j].mask > 0.5, agents[j].features, lowest));
  }
  return agents.size() == 1 ? fused.clone() : fused;
}

torch::Tensor AttentionFusion(const std::vector<AgentMap>& agents, bool observed_only) {
  return WeightedSum(agents, AttentionWeights(agents, observed_only));
}

torch::Tensor AttentionWeights(const std::vector<AgentMap>& agents, bool observed_only) {
  CheckAgents(agents);
  const torch::Tensor& ego = agents[0].features;
  const double scale = 1.0 / std::sqrt(static_cast<double>(ego.size(0)));
  const float lowest = -std::numeric_limits<float>::infinity();
  // With observed_only: the cells some checked agent observed, [ny, nx], and each agent's own.
  std::vector<torch::Tensor> observed;
  torch::Tensor anyone;
  if (observed_only) {
    for (std::size_t j = 0; j < agents.size(); ++j) {
      const AgentMap& a = agents[j];
      torch::Tensor o = (a.observed.defined() ? a.observed : a.mask)[0] > 0.5f;
      if (j > 0) o = o & (a.mask[0] >= 0.5f);  // an agent observes only what its grid covers
      observed.push_back(o);
      if (!a.unchecked) anyone = anyone.defined() ? anyone | o : o;
    }
  }
  // Score of agent j for the ego's query at every cell, [N, ny, nx]; -inf where j is blind (or,
  // with observed_only and j checked, did not observe a cell a checked agent observed).
  std::vector<torch::Tensor> scores;
  for (std::size_t j = 0; j < agents.size(); ++j) {
    torch::Tensor score = (agents[j].features * ego).sum(0) * scale;
    if (j > 0) score = score.masked_fill(agents[j].mask[0] < 0.5, lowest);
    if (observed_only && !agents[j].unchecked && anyone.defined()) {
      score = score.masked_fill(anyone & ~observed[j], lowest);
    }
    scores.push_back(score);
  }
  return torch::softmax(torch::stack(scores), 0);  // [N, ny, nx]
}

torch::Tensor WeightedSum(const std::vector<AgentMap>& agents, const torch::Tensor& weights) {
  CheckAgents(agents);
  const torch::Tensor& ego = agents[0].features;
  if (weights.dim() != 3 || weights.size(0) != static_cast<std::int64_t>(agents.size()) ||
      weights.size(1) != ego.size(1) || weights.size(2) != ego.size(2)) {
    throw MakeError("feature fusion: weights of shape ", weights.sizes(), " for ", agents.size(),
                    " agents (expected [N, ny, nx])");
  }
  torch::Tensor fused = ego * weights[0];
  for (std::size_t j = 1; j < agents.size(); ++j) {
    fused = fused + agents[j].features * weights[static_cast<std::int64_t>(j)];
  }
  return fused;
}

torch::Tensor TcmBaseWeights(const std::vector<AgentMap>& agents, const tcm::TcmConfig& config) {
  return AttentionWeights(agents, config.base == "observed");
}

torch::Tensor TcmBase(const std::vector<AgentMap>& agents, const tcm::TcmConfig& config) {
  return WeightedSum(agents, TcmBaseWeights(agents, config));
}

tcm::AgentMeta MetaOf(const std::vector<AgentMap>& agents) {
  tcm::AgentMeta meta;
  for (const AgentMap& a : agents) {
    meta.delay_s.push_back(a.delay_s);
    meta.confirmed.push_back(!a.unchecked);
    meta.observed.push_back(a.observed);
  }
  return meta;
}

namespace {

torch::Tensor FuseMax(const std::vector<AgentMap>& agents, const MethodLayers&) {
  return MaxFusion(agents);
}

torch::Tensor FuseAttention(const std::vector<AgentMap>& agents, const MethodLayers&) {
  return AttentionFusion(agents);
}

// The TCM over AttFuse as the base fusion, from the run-time start noise (kRunTimeSeed);
// codiff-latent's senders' latents are their condition as they came.
torch::Tensor FuseBySampling(const std::vector<AgentMap>& agents, const MethodLayers& layers) {
  std::vector<torch::Tensor> maps, masks, latents;
  for (const AgentMap& a : agents) {
    maps.push_back(a.features), masks.push_back(a.mask), latents.push_back(a.latent);
  }
  tcm::TcmLayers tcm = layers.tcm;  // torch runs a module through a non-const handle
  const torch::Tensor weights = TcmBaseWeights(agents, tcm->config());
  const tcm::AgentMeta meta = MetaOf(agents);
  return tcm->Fuse(WeightedSum(agents, weights), maps, masks, tcm::kRunTimeSeed, latents, weights,
                   &meta);
}

// The TCM's path without sampling: the base's latent decoded as the weights decode. Residual
// decoding of an unchanged latent, base + D(z) - D(z), is the base itself: no codec pass.
torch::Tensor FuseTcmBase(const std::vector<AgentMap>& agents, const MethodLayers& layers) {
  const torch::Tensor base = TcmBase(agents, layers.tcm->config());
  if (layers.tcm->config().decode == "residual") return base;
  tcm::LatentCodec codec = layers.tcm->codec();
  return codec->Decode(codec->Encode(base.unsqueeze(0)))[0];
}

torch::Tensor FuseV2VNet(const std::vector<AgentMap>& agents, const MethodLayers& layers) {
  const StackedAgents s = Stack(agents);
  V2VNetLayers v2vnet = layers.v2vnet;
  return v2vnet->forward(s.maps, s.masks);
}

torch::Tensor FuseV2XViT(const std::vector<AgentMap>& agents, const MethodLayers& layers) {
  const StackedAgents s = Stack(agents);
  V2XViTLayers v2xvit = layers.v2xvit;
  return v2xvit->forward(s.maps, s.masks, s.infrastructure, s.delay_s);
}

bool Has(const MethodLayers& layers, FeatureMethod::Layers needed) {
  switch (needed) {
    case FeatureMethod::Layers::kNone:
      return true;
    case FeatureMethod::Layers::kV2VNet:
      return static_cast<bool>(layers.v2vnet);
    case FeatureMethod::Layers::kV2XViT:
      return static_cast<bool>(layers.v2xvit);
    case FeatureMethod::Layers::kTcm:
      return static_cast<bool>(layers.tcm);
  }
  return false;
}

}  // namespace

const std::vector<FeatureMethod>& FeatureMethods() {
  using L = FeatureMethod::Layers;
  // name, layers, scales, sample, latent, fuse, weights of, motion-compensated, summary
  static const std::vector<FeatureMethod> kMethods{
      {"fcooper", L::kNone, false, false, false, FuseMax, "", false,
       "warped BEV maps, element-wise max (F-Cooper)"},
      {"fcooper-mc", L::kNone, false, false, false, FuseMax, "fcooper", true,
       "fcooper with each delayed sender's moving objects moved to now on its map: the cells of "
       "each box, by late-mc's velocities (feature-level motion compensation, standing in for "
       "CoBEVFlow)"},
      {"attfuse", L::kNone, false, false, false, FuseAttention, "", false,
       "warped BEV maps, per-cell attention (AttFuse)"},
      {"coalign", L::kNone, true, false, false, nullptr, "", false,
       "warped maps of every backbone scale, element-wise max (CoAlign's fusion)"},
      {"v2vnet", L::kV2VNet, false, false, false, FuseV2VNet, "", false,
       "warped BEV maps, message passing + ConvGRU (V2VNet)"},
      {"v2xvit", L::kV2XViT, false, false, false, FuseV2XViT, "", false,
       "warped BEV maps, agent-type and delay-aware attention + window attention (V2X-ViT)"},
      {"codiff", L::kTcm, false, true, false, FuseBySampling, "", false,
       "warped BEV maps, AttFuse then latent conditional diffusion (CoDiff's TCM)"},
      {"codiff-latent", L::kTcm, false, true, true, FuseBySampling, "codiff", false,
       "codiff whose senders send the TCM codec's latent E(F) (C / tau channels) instead of their "
       "map; the ego warps the latent, decodes it in its frame and fuses as codiff"},
      {"codiff-base", L::kTcm, false, false, false, FuseTcmBase, "codiff", false,
       "codiff without diffusion: AttFuse through the latent codec"},
  };
  return kMethods;
}

const FeatureMethod& CheckMethod(const std::string& who, const std::string& method,
                                 const MethodLayers& layers) {
  const FeatureMethod* entry = FindFeatureMethod(method);
  if (entry == nullptr) {
    std::string names;
    for (const FeatureMethod& m : FeatureMethods())
      names += (names.empty() ? "" : " | ") + std::string(m.name);
    throw MakeError(who, ": unknown method '", method, "' (", names, ")");
  }
  if (!Has(layers, entry->layers)) {
    throw MakeError(who, ": ", method, " needs weights trained for it (", TrainingCommand(method),
                    "); these have none of its layers");
  }
  return *entry;
}

const FeatureMethod* FindFeatureMethod(const std::string& method) {
  for (const FeatureMethod& m : FeatureMethods()) {
    if (method == m.name) return &m;
  }
  return nullptr;
}

bool FusesScales(const std::string& method) {
  const FeatureMethod* m = FindFeatureMethod(method);
  return m != nullptr && m->fuses_scales;
}

bool UsesTcm(const std::string& method) {
  const FeatureMethod* m = FindFeatureMethod(method);
  return m != nullptr && m->layers == FeatureMethod::Layers::kTcm;
}

std::string TrainingCommand(const std::string& method) {
  return UsesTcm(method) ? "codiff train tcm" : "codiff train fusion --method " + method;
}

bool SamplesTcm(const std::string& method) {
  const FeatureMethod* m = FindFeatureMethod(method);
  return m != nullptr && m->samples_tcm;
}

bool SendsLatent(const std::string& method) {
  const FeatureMethod* m = FindFeatureMethod(method);
  return m != nullptr && m->sends_latent;
}

std::vector<torch::Tensor> FuseAgentScales(const std::string& method,
                                           const std::vector<std::vector<AgentMap>>& per_scale,
                                           const MethodLayers& layers) {
  if (!CheckMethod("feature fusion", method, layers).fuses_scales) {
    throw MakeError("feature fusion: ", method, " fuses the neck's map, not every scale");
  }
  std::vector<torch::Tensor> fused;
  for (const std::vector<AgentMap>& agents : per_scale) fused.push_back(MaxFusion(agents));
  return fused;
}

torch::Tensor FuseAgents(const std::string& method, const std::vector<AgentMap>& agents,
                         const MethodLayers& layers) {
  const FeatureMethod& entry = CheckMethod("feature fusion", method, layers);
  if (entry.fuses_scales) {
    throw MakeError("feature fusion: ", method, " fuses every scale (FuseAgentScales)");
  }
  return entry.fuse(agents, layers);
}

}  // namespace codiff::pipeline::fusion
