#include "pipeline/fusion/training.h"

#include <algorithm>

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

  torch::Tensor Fuse(const torch::Tensor& features,
                     const std::vector<DetectorSample>& batch) const override {
    const FeatureGrid grid = FeatureGrid::OfDetector(detector_.config());
    std::vector<torch::Tensor> fused;
    for (std::size_t b = 0; b < batch.size(); ++b) {
      std::vector<AgentMap> agents{{features[static_cast<std::int64_t>(b)],
                                    torch::ones({1, grid.ny, grid.nx}, features.options()),
                                    batch[b].infrastructure, 0.0}};
      for (const DetectorSample::Sender& sender : batch[b].senders) {
        torch::Tensor map;
        {
          // As at run time: eval mode (batch norm's running statistics, which the ego's
          // training batches keep up to date), no gradients. The ego's pass and the heads stay
          // in training mode.
          torch::NoGradGuard no_grad;
          detector_.state().net->eval();
          DetectorSample sweep;
          sweep.x = sender.x, sweep.y = sender.y, sweep.z = sender.z;
          sweep.intensity = sender.intensity;
          const std::optional<detail::HeadOutput> out = detail::Forward(detector_.state(), sweep);
          detector_.state().net->train();
          if (!out) continue;
          map = out->features[0];
        }
        const WarpedFeatures w =
            WarpToEgo(map, calib::Pose2d{sender.x_m, sender.y_m, sender.yaw}, grid);
        agents.push_back({w.features, w.mask, sender.infrastructure, sender.delay_s});
      }
      fused.push_back(FuseAgents(method_, agents, *detector_.state().net));
    }
    return torch::stack(fused);
  }

 private:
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
