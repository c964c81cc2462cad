#pragma once
// Training of the TCM's denoiser on a latent level (latent_level.h): each step a batch of crops of
// the level's records, the denoiser alone trained (the encoder, base fusion and codec made the
// records and stay as they were), in the arm TcmConfig::process names:
//
//   ddpm       ε-prediction over the full range t ∈ 0 .. T − 1 with x_t = √ᾱ_t x0 + √(1 − ᾱ_t) ε,
//              x0 = E(truth) (target "truth") or E(base) (target "fused": the paper's own target,
//              which can be learnt by copying), L = w_t ‖ε̂ − ε‖², w_t min-SNR-γ
//              (TcmConfig::min_snr_gamma; 1 with γ = 0).
//   bridge     x0-prediction on the bridge from E(truth) (s = 0) to E(base) (s = 1),
//              s ~ U(0, 1] with a quarter of the draws at s = 1 (where every run starts),
//              L = ‖x̂0 − E(truth)‖², or with x0_loss "decoded" ‖D(x̂0) − D(E(truth))‖²
//              through the frozen decoder (the map the heads read).
//   regressor  s = 1 only: one deterministic call from E(base), L = ‖x̂0 − E(truth)‖².
//
// With condition "none" the same arms train without the agents' latents (the zeroed-condition
// control). Crops are centred, with probability `oversample`, on a cell drawn in proportion to
// |E(truth) − E(base)| (where the base is wrong), else on a uniform cell. Every draw comes from
// the training seed and the step, so a resumed run continues exactly.
//
//   LatentTrainer trainer(&detector, train, level, /*crop=*/64);
//   while (trainer.step() < train.steps) trainer.Step();

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/detector/detector.h"
#include "pipeline/detector/trainer.h"
#include "pipeline/tcm/latent_level.h"  // torch-free

namespace codiff::pipeline::tcm {

struct LatentStepLoss {
  double loss = 0;
  double learning_rate = 0;
  double data_seconds = 0, step_seconds = 0;  ///< making the batch of crops; the whole step
};

/// What the validation measures on records [0, n) of a level, whole, with fixed draws: the arm's
/// own loss, and the run-time sample's squared error to E(truth) over E(base)'s (below 1: the
/// sampler moves E(base) towards E(truth)).
struct LatentValidation {
  double loss = 0;
  double sample_error = 0, base_error = 0;
  double ratio() const { return base_error > 0 ? sample_error / base_error : 0.0; }
};

class LatentTrainer {
 public:
  /// `detector` (trained for "codiff", the level's frozen parts) is trained in place and must
  /// outlive the trainer; its denoiser starts afresh (seeded by the training seed).
  /// @throws codiff::Error for weights without a TCM, a crop that is not a multiple of 4 or
  /// larger than the records, or a level of other latent channels or slots than the weights'.
  LatentTrainer(Detector* detector, const TrainConfig& config,
                std::shared_ptr<const LatentLevel> level, int crop, double oversample = 0.5);
  ~LatentTrainer();
  LatentTrainer(const LatentTrainer&) = delete;
  LatentTrainer& operator=(const LatentTrainer&) = delete;

  LatentStepLoss Step();
  std::int64_t step() const { return step_; }
  std::int64_t trained_parameters() const;

  /// The averaged weights (TrainConfig::ema_decay) in place of the live ones, or back.
  void SwapAveragedWeights();
  LatentValidation Validate(const LatentLevel& level, std::int64_t records);

  /// Weights, optimiser, averaged weights, step and `stream` (DetectorTrainer's format).
  void SaveCheckpoint(const std::string& path, const StreamRecord& stream = {}) const;
  /// @throws codiff::Error if the file is missing, corrupt, of another config or recorded
  /// another stream than `stream`.
  void LoadCheckpoint(const std::string& path, const StreamRecord& stream = {});

 private:
  Detector* detector_;
  TrainConfig config_;
  std::shared_ptr<const LatentLevel> level_;
  int crop_;
  double oversample_;
  struct State;
  std::unique_ptr<State> state_;
  std::int64_t step_ = 0;
};

}  // namespace codiff::pipeline::tcm
