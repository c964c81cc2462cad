#pragma once
// Training of the Time Calibration Module (`codiff train tcm`), in the paper's stages (CoDiff,
// Huang et al., §Training details), over cooperative samples (DetectorSample::senders, as
// `codiff train fusion` draws them). The encoder of the detector stays frozen throughout (eval
// mode, no gradients: the base fusion's, AttFuse's, weights); every stage trains one part:
//
//   ae         the latent codec: L_cmp on the base fusion's map and on the ego's own map
//              (pipeline/tcm/tcm_layers.h), + λ · the detection loss of the frozen heads over
//              D(E(base)), so that the reconstruction keeps what the heads read.
//   diffusion  the denoiser: x0 = E(target) — the base fusion of the messages as received
//              ("fused", the paper's) or of the senders' sweeps of tick t with true poses
//              ("truth") —, t uniform in 0 .. t_start, z_t = sqrt(ᾱ_t) x0 + sqrt(1 − ᾱ_t) ε,
//              L_LDM = ‖ε − ε_θ(z_t, t, y_cond)‖² (mean), + λ · the detection loss of the
//              frozen heads over D(x̂0), x̂0 = (z_t − sqrt(1 − ᾱ_t) ε_θ) / sqrt(ᾱ_t): the
//              one-step clean estimate, whose gradient reaches ε_θ through the frozen decoder.
//   finetune   the heads, on the map the run-time sampler gives (TcmLayers::Fuse, no gradient
//              through it).
//
//   TcmTrainer trainer(&detector, train, TcmStage::kDiffusion);
//   trainer.Step(batch_of_cooperative_samples);

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/detector/detector.h"
#include "pipeline/detector/trainer.h"

namespace codiff::pipeline::tcm {

enum class TcmStage { kAutoencoder, kDiffusion, kFinetune };
/// "ae", "diffusion", "finetune". @throws codiff::Error starting with `who` otherwise.
TcmStage ParseTcmStage(const std::string& name, const std::string& who);
const char* TcmStageName(TcmStage stage);
const std::vector<std::string>& TcmStageNames();

struct TcmStepLosses {
  double total = 0;
  double compression = 0;  ///< L_cmp (ae)
  double diffusion = 0;    ///< L_LDM (diffusion)
  double heatmap = 0, box = 0;
  int objects = 0;
  double learning_rate = 0;
};

class TcmTrainer {
 public:
  /// `detector` (trained for "codiff") is trained in place and must outlive the trainer.
  /// @throws codiff::Error for weights without the TCM's layers.
  TcmTrainer(Detector* detector, const TrainConfig& config, TcmStage stage);
  ~TcmTrainer();
  TcmTrainer(const TcmTrainer&) = delete;
  TcmTrainer& operator=(const TcmTrainer&) = delete;

  TcmStepLosses Step(std::vector<DetectorSample> batch, bool augment = true);
  std::int64_t step() const { return step_; }
  /// Parameters the stage trains.
  std::int64_t trained_parameters() const;

  /// Weights, optimiser state, step, stage and `stream` (as DetectorTrainer's).
  void SaveCheckpoint(const std::string& path, const StreamRecord& stream = {}) const;
  /// @throws codiff::Error if the file is missing, corrupt, of another config or stage, or
  /// recorded another stream than `stream`.
  void LoadCheckpoint(const std::string& path, const StreamRecord& stream = {});

 private:
  Detector* detector_;
  TrainConfig config_;
  TcmStage stage_;
  struct State;
  std::unique_ptr<State> state_;
  std::int64_t step_ = 0;
};

}  // namespace codiff::pipeline::tcm
