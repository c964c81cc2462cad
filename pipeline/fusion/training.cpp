#include "pipeline/fusion/training.h"

#include <algorithm>
#include <optional>

#include "pipeline/detector/network.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/fusion/warp.h"
#include "sim/base/error.h"

namespace codiff::pipeline::fusion {

LevelAgents SampleAgents(const Detector& detector, const std::vector<torch::Tensor>& own,
                         const DetectorSample& sample, bool scales, bool truth,
                         const std::vector<std::vector<torch::Tensor>>* encoded) {
  LevelAgents agents(detector.config(), own, sample.infrastructure,
                     ObservedCells(detector.config(), sample.x, sample.y, sample.z));
  if (encoded && (truth || encoded->size() != sample.senders.size())) {
    throw MakeError(
        "fusion training: senders encoded end to end must be one per sender, of "
        "their own sweeps");
  }
  for (std::size_t i = 0; i < sample.senders.size(); ++i) {
    const DetectorSample::Sender& sender = sample.senders[i];
    const DetectorSample::Sender::Truth& t = sender.truth;
    if (truth && t.x.empty() && !sender.x.empty()) {
      throw MakeError(
          "fusion training: a sample without its senders' true sweeps (sampling's truth)");
    }
    std::vector<torch::Tensor> maps;
    if (encoded) {
      maps = (*encoded)[i];
    } else {
      // As at run time: eval mode (batch norm's running statistics, which the ego's training
      // batches keep up to date), no gradients. The ego's pass and the heads stay in training
      // mode.
      DetectorSample sweep;
      sweep.x = truth ? t.x : sender.x, sweep.y = truth ? t.y : sender.y;
      sweep.z = truth ? t.z : sender.z;
      sweep.intensity = truth ? t.intensity : sender.intensity;
      const std::optional<net::HeadOutput> out = net::ForwardFrozen(detector, sweep);
      if (out && scales) {
        for (const torch::Tensor& s : out->scales) maps.push_back(s[0]);
      } else if (out) {
        maps.push_back(out->features[0]);
      }
    }
    if (maps.empty()) continue;
    agents.Add(maps,
               truth ? calib::Pose2d{t.x_m, t.y_m, t.yaw}
                     : calib::Pose2d{sender.x_m, sender.y_m, sender.yaw},
               sender.infrastructure, truth ? 0.0 : sender.delay_s,
               ObservedCells(detector.config(), truth ? t.x : sender.x, truth ? t.y : sender.y,
                             truth ? t.z : sender.z),
               /*unchecked=*/!truth && !sender.pose_confirmed);
  }
  return agents;
}

namespace {

class TrainingFusion final : public net::BatchFusion {
 public:
  TrainingFusion(const Detector& detector, std::string method)
      : detector_(detector), layers_(LayersOf(detector)), method_(std::move(method)) {}

  bool fuses_scales() const override { return FusesScales(method_); }

  torch::Tensor Fuse(const torch::Tensor& features, const std::vector<DetectorSample>& batch,
                     const net::SenderMaps* senders) const override {
    std::vector<torch::Tensor> fused;
    for (std::size_t b = 0; b < batch.size(); ++b) {
      const LevelAgents agents =
          SampleAgents(detector_, {features[static_cast<std::int64_t>(b)]}, batch[b],
                       /*scales=*/false, /*truth=*/false, senders ? &(*senders)[b] : nullptr);
      fused.push_back(FuseAgents(method_, agents.levels()[0], layers_));
    }
    return torch::stack(fused);
  }

  std::vector<torch::Tensor> FuseScales(const std::vector<torch::Tensor>& scales,
                                        const std::vector<DetectorSample>& batch,
                                        const net::SenderMaps* senders) const override {
    std::vector<std::vector<torch::Tensor>> fused(scales.size());  // [scale][sample]
    for (std::size_t b = 0; b < batch.size(); ++b) {
      std::vector<torch::Tensor> own;
      for (const torch::Tensor& s : scales) own.push_back(s[static_cast<std::int64_t>(b)]);
      const std::vector<torch::Tensor> maps =
          FuseAgentScales(method_,
                          SampleAgents(detector_, own, batch[b], /*scales=*/true, /*truth=*/false,
                                       senders ? &(*senders)[b] : nullptr)
                              .levels(),
                          layers_);
      for (std::size_t i = 0; i < maps.size(); ++i) fused[i].push_back(maps[i]);
    }
    std::vector<torch::Tensor> out;
    for (const std::vector<torch::Tensor>& f : fused) out.push_back(torch::stack(f));
    return out;
  }

 private:
  const Detector& detector_;
  MethodLayers layers_;
  std::string method_;
};

}  // namespace

std::shared_ptr<const net::BatchFusion> MakeTrainingFusion(const Detector& detector,
                                                           const std::string& method) {
  CheckMethod("fusion training", method, LayersOf(detector));
  if (UsesTcm(method)) {
    throw MakeError("fusion training: ", method, " trains stage by stage (codiff train tcm)");
  }
  return std::make_shared<TrainingFusion>(detector, method);
}

}  // namespace codiff::pipeline::fusion
