#pragma once
// Training of the detector: global augmentation (flip, rotation, scaling), centre-head targets,
// heatmap focal + box L1 + KL-uncertainty losses, Adam with warm-up and cosine decay;
// checkpoints that hold weights, optimiser state and step, so a run resumes where it stopped.

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/detector/detector.h"

namespace codiff::pipeline {

struct TrainConfig {
  int steps = 6000;
  int batch_size = 2;
  double learning_rate = 2e-3;
  double weight_decay = 1e-4;
  int warmup_steps = 200;
  double final_learning_rate_fraction = 0.05;  ///< cosine decay down to this fraction
  bool flip = true;                            ///< mirror y with probability 0.5
  double rotation_deg = 180.0;                 ///< uniform in ± (180: every heading)
  std::vector<double> scale{0.95, 1.05};
  std::int64_t seed = 7;
  /// Decay of the weights' exponential moving average (0: none). With one, the weights a run
  /// writes out and validates are the average (Polyak averaging), the checkpoint keeps both.
  double ema_decay = 0.0;
  template <class A>
  void Serialize(A* a) {
    a->Visit("steps", &steps);
    a->Visit("batch_size", &batch_size);
    a->Visit("learning_rate", &learning_rate);
    a->Visit("weight_decay", &weight_decay);
    a->Visit("warmup_steps", &warmup_steps);
    a->Visit("final_learning_rate_fraction", &final_learning_rate_fraction);
    a->Visit("flip", &flip);
    a->Visit("rotation_deg", &rotation_deg);
    a->Visit("scale", &scale);
    a->Visit("seed", &seed);
    a->Visit("ema_decay", &ema_decay);
  }
  /// @throws codiff::Error naming `source` and the field.
  void Validate(const std::string& source) const;
};

struct StepLosses {
  double total = 0, heatmap = 0, box = 0, uncertainty = 0;
  int objects = 0;  ///< regression targets in the batch
  double learning_rate = 0;
};

/// The learning rate of step `step`: linear warm-up, then cosine decay to the final fraction.
double ScheduledLearningRate(const TrainConfig& config, std::int64_t step);

/// Global augmentation of a sample (points and boxes together), drawn from `seed`.
void Augment(const TrainConfig& config, std::uint64_t seed, DetectorSample* sample);

/// What draws a training run's samples, as (setting, value) pairs in the words of the command
/// that trains ("--scenario", "a.yaml (fnv1a64 ...)"). A checkpoint records it, and resuming it
/// under another is refused: the resumed run replays its stream to the checkpoint's step, and
/// another stream would go on from there with samples the checkpoint's run never drew.
using StreamRecord = std::vector<std::pair<std::string, std::string>>;

namespace net {
class BatchFusion;  // network.h
}

class DetectorTrainer {
 public:
  /// Trains `detector` in place (it must outlive the trainer). With `fusion`, each sample's map
  /// is fused with its senders' (DetectorSample::senders) before the heads, as a feature-fusion
  /// method does at run time (pipeline/fusion/intermediate.h: MakeTrainingFusion).
  DetectorTrainer(Detector* detector, const TrainConfig& config,
                  std::shared_ptr<const net::BatchFusion> fusion = nullptr);
  ~DetectorTrainer();
  DetectorTrainer(const DetectorTrainer&) = delete;
  DetectorTrainer& operator=(const DetectorTrainer&) = delete;
  DetectorTrainer(DetectorTrainer&&) = delete;
  DetectorTrainer& operator=(DetectorTrainer&&) = delete;

  /// With a fusion: before step `step` only the heads learn, over maps the encoder computes in
  /// eval mode without gradients (as at run time). Fused maps are new to heads trained on one
  /// agent's: their first losses (the uncertainty term above all) would otherwise shake the
  /// encoder's weights before the heads have adapted.
  void TrainHeadsOnlyUntil(std::int64_t step) { heads_only_until_ = step; }
  /// With a fusion, after the heads-only steps: whether each sample's senders are encoded in the
  /// same pass as the samples, in training mode and with gradients (end to end, as F-Cooper,
  /// AttFuse, CoAlign, V2VNet and V2X-ViT train), rather than frozen as at run time (default).
  void TrainSendersEndToEnd(bool on) { senders_end_to_end_ = on; }
  /// One optimiser step on `batch` (augmented here when `augment`).
  StepLosses Step(std::vector<DetectorSample> batch, bool augment = true);
  std::int64_t step() const { return step_; }

  /// With TrainConfig::ema_decay: exchanges the detector's weights (and normalisation
  /// statistics) with their moving average; a second call swaps them back. Without: nothing.
  /// The average's decay ramps up as min(ema_decay, (1 + k) / (10 + k)) over the k steps of
  /// this trainer, so the first steps are not frozen at the starting weights.
  void SwapAveragedWeights();

  /// Weights, optimiser state, step, the moving average and `stream`, atomically.
  void SaveCheckpoint(const std::string& path, const StreamRecord& stream = {}) const;
  /// @throws codiff::Error if the file is missing, corrupt, of another architecture, or recorded
  /// another stream than `stream` (net::CheckStreamRecord).
  void LoadCheckpoint(const std::string& path, const StreamRecord& stream = {});

 private:
  Detector* detector_;
  TrainConfig config_;
  struct Optimizer;
  std::unique_ptr<Optimizer> optimizer_;
  struct Average;
  std::unique_ptr<Average> average_;  ///< null without ema_decay
  std::shared_ptr<const net::BatchFusion> fusion_;
  std::int64_t heads_only_until_ = 0;
  bool senders_end_to_end_ = false;
  std::int64_t step_ = 0;
};

}  // namespace codiff::pipeline
