#pragma once
// The settings of the Time Calibration Module (CoDiff, Huang et al., §TCM) that weights trained
// for "codiff" store with them (DetectorConfig::tcm). Torch-free.
//
// Architecture (fixed by the weights): the compression rate τ, the condition mode, the number of
// condition slots and the denoiser's width. Sampling (a setting of each run, defaulting to what
// the weights were trained for): the schedule's length T, the start step and the sampler.

#include <string>
#include <vector>

namespace codiff::pipeline::tcm {

/// DetectorConfig::trained_for of weights that carry a TCM (`codiff train tcm`).
inline constexpr const char* kTrainedFor = "codiff";
/// DetectorConfig::trained_for of the weights a new TCM starts from: its base fusion's, AttFuse.
inline constexpr const char* kBaseTrainedFor = "attfuse";

struct TcmConfig {
  /// τ: the latent has the feature map's channels / τ channels (the paper's 32: 256 → 8).
  int compression_rate = 32;
  /// How the denoiser reads the agents' latents: "concat" (stacked on its input's channels, one
  /// slot per agent, with the slot's mask), "meta" (as concat, and per slot what says where the
  /// base may be wrong: the message's age, whether an aligner confirmed its pose, and the cells
  /// its own sweep observed), "add" (their mask-weighted mean added to the noisy latent), "none"
  /// (not at all).
  std::string condition = "concat";
  int slots = 5;   ///< condition slots: the ego and up to slots − 1 senders, nearest first
  int width = 32;  ///< the denoiser UNet's base width (channels at its first level)
  /// Self-attention over the cells at the denoiser's lowest resolution (H/4). Weights stored
  /// before the field have none.
  bool attention = false;
  std::string schedule = "cosine";  ///< linear | cosine
  int timesteps = 1000;             ///< T
  /// t_start: sampling starts from the base fusion's latent noised to this step (T − 1: from
  /// noise alone). Stage 2 trains the denoiser on steps 0 .. start_step.
  int start_step = 250;
  std::string sampler = "ddim";  ///< ddim | ddpm
  int sampling_steps = 1;        ///< k
  /// The clean latent stage 2 learns: "fused" (the base fusion of the messages as received, the
  /// paper's) or "truth" (the base fusion of every agent's sweep of tick t placed with the true
  /// poses: the testbed's own target, no dataset has it).
  std::string target = "fused";
  /// What stage 2 noises to make the denoiser's input: "target" (z_t = √ᾱ_t x0 + √(1 − ᾱ_t) ε
  /// with t uniform in 0 .. start_step, and ε_θ learns ε: the paper's, DDPM's) or "base" (z =
  /// √ᾱ E(base) + √(1 − ᾱ) ε at t = start_step, as sampling starts, and ε_θ learns ε* = (z −
  /// √ᾱ x0) / √(1 − ᾱ), the ε whose one DDIM step lands on x0: it learns the one step a run
  /// with k = 1 takes, from where that run starts; with target "fused" ε* = ε). A record of the
  /// training, like `target`; weights stored before the field read "target". "base" trains the
  /// step at start_step alone: a run with more steps or another start runs steps it never saw.
  std::string noised_from = "target";
  /// λ of the detection loss (heads over the decoded map) beside L_cmp (stage 1) and L_LDM
  /// (stage 2).
  double detection_weight = 0.5;
  /// How the sampled latent becomes the fused map: "full" (D(ẑ0), the paper's) or "residual"
  /// (base + D(ẑ0) − D(E(base)): the TCM's correction decoded over the uncompressed base fusion,
  /// so that what the codec loses of the base is not lost). Fixed by the heads' training; weights
  /// stored before the field read "full".
  std::string decode = "full";
  /// The base fusion the TCM starts from and corrects: "observed" (AttFuse over the agents whose
  /// own sweep observed the cell, where any did; a sender whose pose no aligner confirmed joins
  /// every cell as in plain AttFuse and leaves no one out: a cell only a confirmed partner saw is
  /// not averaged with the others' empty maps) or "all" (AttFuse over every agent whose grid
  /// covers the cell, OpenCOOD's AttFusion). A setting of each run; weights stored before the
  /// field (trained on "all") read "observed", which scores higher with them (docs/tcm.md,
  /// "Base fusion over the observing agents").
  std::string base = "observed";
  /// What carries E(base) to the clean latent: "ddpm" (the schedule's diffusion, ε-prediction:
  /// the paper's), "bridge" (a Brownian bridge from E(truth) at s = 0 to E(base) at s = 1,
  /// x0-prediction, sampled from E(base) itself in sampling_steps steps: diffusion.h) or
  /// "regressor" (one deterministic call, ẑ0 = E(base) + the UNet's output: the control).
  /// Weights stored before the field read "ddpm".
  std::string process = "ddpm";
  /// η of the bridge: the standard deviation of its noise at s is η √(s (1 − s)).
  double bridge_noise = 0.2;
  /// γ of min-SNR weighting of the ε loss (ddpm trained on a latent level; 0: unweighted). A
  /// record of the training.
  double min_snr_gamma = 0.0;
  /// Where the x0-predicting arms (bridge, regressor) measure their error on a latent level:
  /// "latent" (‖x̂0 − E(truth)‖²) or "decoded" (‖D(x̂0) − D(E(truth))‖² through the frozen
  /// decoder: the map the heads read). A record of the training.
  std::string x0_loss = "latent";
  template <class A>
  void Serialize(A* a) {
    a->Visit("compression_rate", &compression_rate);
    a->Visit("condition", &condition);
    a->Visit("slots", &slots);
    a->Visit("width", &width);
    a->Visit("attention", &attention);
    a->Visit("schedule", &schedule);
    a->Visit("timesteps", &timesteps);
    a->Visit("start_step", &start_step);
    a->Visit("sampler", &sampler);
    a->Visit("sampling_steps", &sampling_steps);
    a->Visit("target", &target);
    a->Visit("noised_from", &noised_from);
    a->Visit("detection_weight", &detection_weight);
    a->Visit("decode", &decode);
    a->Visit("base", &base);
    a->Visit("process", &process);
    a->Visit("bridge_noise", &bridge_noise);
    a->Visit("min_snr_gamma", &min_snr_gamma);
    a->Visit("x0_loss", &x0_loss);
  }
  /// Checks every field; `channels`: the feature map's. @throws codiff::Error naming `source`
  /// and the field.
  void Validate(const std::string& source, int channels) const;
  int latent_channels(int channels) const { return channels / compression_rate; }
};

const std::vector<std::string>& ConditionModes();  ///< none, add, concat, meta
const std::vector<std::string>& Processes();       ///< ddpm, bridge, regressor
const std::vector<std::string>& TcmTargets();      ///< fused, truth
const std::vector<std::string>& NoisedFrom();      ///< target, base
const std::vector<std::string>& DecodeModes();     ///< full, residual
const std::vector<std::string>& Samplers();        ///< ddim, ddpm
const std::vector<std::string>& BaseFusions();     ///< all, observed
/// "a | b | c": the names as an expectation in an error message.
std::string Listed(const std::vector<std::string>& names);

}  // namespace codiff::pipeline::tcm
