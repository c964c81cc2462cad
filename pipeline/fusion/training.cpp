#include "pipeline/fusion/training.h"

#include <algorithm>
#include <optional>

#include "pipeline/detector/network.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/fusion/warp.h"
#include "sim/error.h"

namespace codiff::pipeline::fusion {

namespace {

class TrainingFusion final : public detail::BatchFusion {
 public:
  TrainingFusion(const Detector& detector, std::string method)
      : detector_(detector), method_(std::move(method)) {}

  bool fuses_scales() const override { return FusesScales(method_); }

  torch::Tensor Fuse(const torch::Tensor& features,
                     const std::vector<DetectorSample>& batch) const override {
    std::vector<torch::Tensor> fused;
    for (std::size_t b = 0; b < batch.size(); ++b) {
      const std::vector<std::vector<AgentMap>> agents =
          Agents({features[static_cast<std::int64_t>(b)]}, batch[b], /*scales=*/false);
      fused.push_back(FuseAgents(method_, agents[0], *detector_.state().net));
    }
    return torch::stack(fused);
  }

  std::vector<torch::Tensor> FuseScales(const std::vector<torch::Tensor>& scales,
                                        const std::vector<DetectorSample>& batch) const override {
    std::vector<std::vector<torch::Tensor>> fused(scales.size());  // [scale][sample]
    for (std::size_t b = 0; b < batch.size(); ++b) {
      std::vector<torch::Tensor> own;
      for (const torch::Tensor& s : scales) own.push_back(s[static_cast<std::int64_t>(b)]);
      const std::vector<torch::Tensor> maps =
          FuseAgentScales(method_, Agents(own, batch[b], /*scales=*/true), *detector_.state().net);
      for (std::size_t i = 0; i < maps.size(); ++i) fused[i].push_back(maps[i]);
    }
    std::vector<torch::Tensor> out;
    for (const std::vector<torch::Tensor>& f : fused) out.push_back(torch::stack(f));
    return out;
  }

 private:
  // Per level (the neck's map, or each of Encode()'s scales), the sample's own map and its
  // senders' warped into its frame.
  std::vector<std::vector<AgentMap>> Agents(const std::vector<torch::Tensor>& own,
                                            const DetectorSample& sample, bool scales) const {
    std::vector<std::vector<AgentMap>> agents(own.size());
    std::vector<FeatureGrid> grids;
    for (std::size_t i = 0; i < own.size(); ++i) {
      grids.push_back(FeatureGrid::OfDetector(detector_.config(), scales ? 1 << i : 1));
      agents[i].push_back({own[i], torch::ones({1, grids[i].ny, grids[i].nx}, own[i].options()),
                           sample.infrastructure, 0.0});
    }
    for (const DetectorSample::Sender& sender : sample.senders) {
      std::optional<detail::HeadOutput> out;
      {
        // As at run time: eval mode (batch norm's running statistics, which the ego's training
        // batches keep up to date), no gradients. The ego's pass and the heads stay in training
        // mode.
        torch::NoGradGuard no_grad;
        detector_.state().net->eval();
        DetectorSample sweep;
        sweep.x = sender.x, sweep.y = sender.y, sweep.z = sender.z;
        sweep.intensity = sender.intensity;
        out = detail::Forward(detector_.state(), sweep);
        detector_.state().net->train();
      }
      if (!out) continue;
      const calib::Pose2d X_e_s{sender.x_m, sender.y_m, sender.yaw};
      for (std::size_t i = 0; i < own.size(); ++i) {
        const WarpedFeatures w =
            WarpToEgo(scales ? out->scales[i][0] : out->features[0], X_e_s, grids[i]);
        agents[i].push_back({w.features, w.mask, sender.infrastructure, sender.delay_s});
      }
    }
    return agents;
  }

  const Detector& detector_;
  std::string method_;
};

}  // namespace

std::shared_ptr<const detail::BatchFusion> MakeTrainingFusion(const Detector& detector,
                                                              const std::string& method) {
  CheckMethod("fusion training", method, *detector.state().net);
  return std::make_shared<TrainingFusion>(detector, method);
}

}  // namespace codiff::pipeline::fusion
