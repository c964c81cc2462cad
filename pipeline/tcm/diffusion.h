#pragma once
// The diffusion process of the Time Calibration Module (CoDiff, Huang et al., §TCM), kept apart
// from any network: noise schedules, the forward process q(x_t | x_0), and the DDPM and DDIM
// samplers as free functions over an ε-predicting denoiser callback, so that they can be tested
// with analytic denoisers. The sampling noise comes from a seeded generator of the caller's.
//
//   const NoiseSchedule schedule = NoiseSchedule::Named("cosine", 1000, "tcm config");
//   torch::Tensor x0 = Sample(Sampler::kDdim, schedule, denoiser, x_start, /*t_start=*/999,
//                             /*k=*/4, /*seed=*/7);
//
// Steps are indexed t = 0 .. T − 1 (t = 0 carries the least noise, ᾱ_0 = 1 − β_0); "t = −1" is
// the clean sample (ᾱ = 1). A sampler with k steps visits t_start = τ_k > … > τ_1 ≥ 0 evenly and
// then returns the clean estimate; DDPM with k < t_start + 1 runs on the respaced schedule
// β'_i = 1 − ᾱ_{τ_i} / ᾱ_{τ_{i−1}} (Nichol & Dhariwal's respacing), DDIM is the η = 0 update of
// Song et al.

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace codiff::pipeline::tcm {

class NoiseSchedule {
 public:
  /// β_t linear from beta_start to beta_end over `steps` (DDPM's 1e-4 … 0.02 at T = 1000).
  /// Every β must lie in (0, 1): @throws codiff::Error otherwise.
  static NoiseSchedule Linear(int steps, double beta_start = 1e-4, double beta_end = 0.02);
  /// ᾱ_t = f(t + 1) / f(0), f(u) = cos²((u / T + s) / (1 + s) · π / 2) (Nichol & Dhariwal), with
  /// β_t = 1 − ᾱ_t / ᾱ_{t−1} clipped at 0.999.
  static NoiseSchedule Cosine(int steps, double s = 0.008);
  /// "linear" or "cosine". @throws codiff::Error starting with `who` for another name or fewer
  /// than 1 step.
  static NoiseSchedule Named(const std::string& name, int steps, const std::string& who);

  int steps() const { return static_cast<int>(beta_.size()); }
  double beta(int t) const { return beta_.at(static_cast<std::size_t>(t)); }
  /// ᾱ_t; 1 for t = −1.
  double alpha_bar(int t) const;

 private:
  explicit NoiseSchedule(std::vector<double> beta);
  std::vector<double> beta_, alpha_bar_;
};

/// The noise ε̂ a denoiser sees in x_t at step t.
using Denoiser = std::function<torch::Tensor(const torch::Tensor& x_t, int t)>;

/// x_t = sqrt(ᾱ_t) x_0 + sqrt(1 − ᾱ_t) ε.
torch::Tensor AddNoise(const NoiseSchedule& schedule, const torch::Tensor& x0,
                       const torch::Tensor& noise, int t);

/// The clean estimate x̂_0 = (x_t − sqrt(1 − ᾱ_t) ε̂) / sqrt(ᾱ_t).
torch::Tensor PredictClean(const NoiseSchedule& schedule, const torch::Tensor& x_t,
                           const torch::Tensor& eps, int t);

/// The noise whose clean estimate (PredictClean) from x_t at step t is `x0`: (x_t − sqrt(ᾱ_t)
/// x_0) / sqrt(1 − ᾱ_t) — the ε of AddNoise when x_t was noised from x_0, and for x_t noised
/// from another latent the one whose single DDIM step lands on x_0 (stage 2's target with
/// TcmConfig::noised_from "base"; ᾱ_t < 1 at every step of both schedules).
torch::Tensor NoiseTowards(const NoiseSchedule& schedule, const torch::Tensor& x_t,
                           const torch::Tensor& x0, int t);

/// Stage 2's denoiser input and the noise it learns, per sample b of `x0` [B, …] at `steps[b]`
/// with noise `eps`: from the target (`start` undefined), z_t = AddNoise(x0_b, ε_b, t_b) and ε_b
/// itself (DDPM's); from `start` (the base's latent: TcmConfig::noised_from "base"), z_t =
/// AddNoise(start_b, ε_b, t_b) and NoiseTowards(z_t, x0_b, t_b).
/// @throws codiff::Error for shapes that differ or a step count other than B.
struct NoisedLatents {
  torch::Tensor z_t, target_noise;
};
NoisedLatents NoiseForTraining(const NoiseSchedule& schedule, const torch::Tensor& x0,
                               const torch::Tensor& start, const torch::Tensor& eps,
                               const std::vector<int>& steps);

/// t_start = τ_k > … > τ_1 ≥ 0, evenly spaced: τ_i = ⌊i (t_start + 1) / k⌋ − 1.
/// @throws codiff::Error unless 1 ≤ k ≤ t_start + 1.
std::vector<int> SamplingSteps(int t_start, int k);

/// One DDIM (η = 0) step from t to t_prev < t (−1: the clean sample):
/// x_prev = sqrt(ᾱ_prev) x̂_0 + sqrt(1 − ᾱ_prev) ε̂.
torch::Tensor DdimStep(const NoiseSchedule& schedule, const torch::Tensor& x_t,
                       const torch::Tensor& eps, int t, int t_prev);

/// One DDPM step from t to t_prev < t on the respaced β' = 1 − ᾱ_t / ᾱ_prev: the posterior
/// q(x_prev | x_t, x̂_0) = N(μ, σ²) with μ = sqrt(ᾱ_prev) β' / (1 − ᾱ_t) x̂_0 + sqrt(1 − β')
/// (1 − ᾱ_prev) / (1 − ᾱ_t) x_t and σ² = (1 − ᾱ_prev) / (1 − ᾱ_t) β', sampled as μ + σ z.
torch::Tensor DdpmStep(const NoiseSchedule& schedule, const torch::Tensor& x_t,
                       const torch::Tensor& eps, int t, int t_prev, const torch::Tensor& z);

enum class Sampler { kDdpm, kDdim };
/// "ddpm" or "ddim". @throws codiff::Error starting with `who` otherwise.
Sampler ParseSampler(const std::string& name, const std::string& who);

/// The clean estimate after k steps from `x_start` at step t_start (pure noise at T − 1, or a
/// latent noised to t_start with AddNoise). DDPM's noise comes from a generator seeded `seed`.
/// @throws codiff::Error for t_start outside 0 .. T − 1 or k as SamplingSteps, or a denoiser
/// output of another shape than x.
torch::Tensor Sample(Sampler sampler, const NoiseSchedule& schedule, const Denoiser& denoiser,
                     const torch::Tensor& x_start, int t_start, int k, std::uint64_t seed);

/// min-SNR-γ weighting (Hang et al., "Efficient Diffusion Training via Min-SNR Weighting
/// Strategy") of an ε-prediction loss at step t: min(SNR_t, γ) / SNR_t, SNR_t = ᾱ_t / (1 − ᾱ_t).
/// Steps of little noise (high SNR) weigh less, so that the full range of t trains evenly.
double MinSnrWeight(const NoiseSchedule& schedule, int t, double gamma);

// The residual bridge (Brownian bridge between two latents, in the manner of I²SB, Liu et al.,
// and InDI, Delbracio & Milanfar): at time s ∈ [0, 1], x_s = (1 − s) x0 + s y + η √(s (1 − s)) ε,
// from the clean latent x0 (s = 0, E(truth)) to the run-time input y (s = 1, E(base)). The
// network predicts x0 from x_s; sampling starts at y itself (s = 1 has no noise), so every
// training input is of the kind a run gives it.

/// x_s as above, per sample b at s[b] ∈ [0, 1]; x0, y, eps of one shape [B, …].
/// @throws codiff::Error for shapes that differ, s outside [0, 1], η < 0 or an s count ≠ B.
torch::Tensor BridgeNoise(const torch::Tensor& x0, const torch::Tensor& y, const torch::Tensor& eps,
                          const std::vector<double>& s, double eta);

/// One step of the bridge's posterior from s to s_next < s given the estimate x̂0:
/// x_next = x̂0 + (s_next / s)(x_s − x̂0) + η √(s_next (s − s_next) / s) z.
torch::Tensor BridgeStep(const torch::Tensor& x_s, const torch::Tensor& x0_hat, double s,
                         double s_next, double eta, const torch::Tensor& z);

/// What a bridge denoiser returns: x̂0 for x_s at time s.
using BridgeDenoiser = std::function<torch::Tensor(const torch::Tensor& x_s, double s)>;

/// The clean estimate after k bridge steps from y (s = 1 → 0 at s_i = i / k); the posterior's
/// noise comes from a generator seeded `seed` (none with η = 0). @throws codiff::Error for
/// k < 1, η < 0 or a denoiser output of another shape than y.
torch::Tensor SampleBridge(const BridgeDenoiser& denoiser, const torch::Tensor& y, int k,
                           double eta, std::uint64_t seed);

}  // namespace codiff::pipeline::tcm
