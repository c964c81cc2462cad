#include "pipeline/tcm/diffusion.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "sim/base/error.h"

namespace codiff::pipeline::tcm {

NoiseSchedule::NoiseSchedule(std::vector<double> beta) : beta_(std::move(beta)) {
  for (std::size_t t = 0; t < beta_.size(); ++t) {
    if (!(beta_[t] > 0.0 && beta_[t] < 1.0)) {
      throw MakeError("noise schedule: beta_", t, " = ", beta_[t], ", expected in (0, 1)");
    }
  }
  double product = 1.0;
  for (const double b : beta_) alpha_bar_.push_back(product *= 1.0 - b);
}

NoiseSchedule NoiseSchedule::Linear(int steps, double beta_start, double beta_end) {
  std::vector<double> beta;
  for (int t = 0; t < steps; ++t) {
    beta.push_back(steps == 1 ? beta_start
                              : beta_start + (beta_end - beta_start) * t / (steps - 1.0));
  }
  return NoiseSchedule(std::move(beta));
}

NoiseSchedule NoiseSchedule::Cosine(int steps, double s) {
  auto f = [steps, s](double u) {
    const double c = std::cos((u / steps + s) / (1.0 + s) * M_PI / 2.0);
    return c * c;
  };
  std::vector<double> beta;
  for (int t = 0; t < steps; ++t) beta.push_back(std::min(1.0 - f(t + 1.0) / f(t), 0.999));
  return NoiseSchedule(std::move(beta));
}

NoiseSchedule NoiseSchedule::Named(const std::string& name, int steps, const std::string& who) {
  if (steps < 1) throw MakeError(who, ": diffusion steps must be at least 1, got ", steps);
  if (name == "linear") return Linear(steps);
  if (name == "cosine") return Cosine(steps);
  throw MakeError(who, ": unknown noise schedule '", name, "' (linear | cosine)");
}

double NoiseSchedule::alpha_bar(int t) const {
  return t < 0 ? 1.0 : alpha_bar_.at(static_cast<std::size_t>(t));
}

torch::Tensor AddNoise(const NoiseSchedule& schedule, const torch::Tensor& x0,
                       const torch::Tensor& noise, int t) {
  const double a = schedule.alpha_bar(t);
  return std::sqrt(a) * x0 + std::sqrt(1.0 - a) * noise;
}

torch::Tensor PredictClean(const NoiseSchedule& schedule, const torch::Tensor& x_t,
                           const torch::Tensor& eps, int t) {
  const double a = schedule.alpha_bar(t);
  return (x_t - std::sqrt(1.0 - a) * eps) / std::sqrt(a);
}

torch::Tensor NoiseTowards(const NoiseSchedule& schedule, const torch::Tensor& x_t,
                           const torch::Tensor& x0, int t) {
  const double a = schedule.alpha_bar(t);
  return (x_t - std::sqrt(a) * x0) / std::sqrt(1.0 - a);
}

NoisedLatents NoiseForTraining(const NoiseSchedule& schedule, const torch::Tensor& x0,
                               const torch::Tensor& start, const torch::Tensor& eps,
                               const std::vector<int>& steps) {
  if (!x0.sizes().equals(eps.sizes()) || (start.defined() && !start.sizes().equals(x0.sizes())) ||
      x0.dim() < 1 || static_cast<std::int64_t>(steps.size()) != x0.size(0)) {
    throw MakeError(
        "diffusion training: latents, start and noise of one shape and a step per "
        "sample expected");
  }
  std::vector<torch::Tensor> z, target;
  for (std::size_t b = 0; b < steps.size(); ++b) {
    const auto i = static_cast<std::int64_t>(b);
    const torch::Tensor from = start.defined() ? start[i] : x0[i];
    z.push_back(AddNoise(schedule, from, eps[i], steps[b]));
    target.push_back(start.defined() ? NoiseTowards(schedule, z.back(), x0[i], steps[b]) : eps[i]);
  }
  return {torch::stack(z), torch::stack(target)};
}

std::vector<int> SamplingSteps(int t_start, int k) {
  if (k < 1 || k > t_start + 1) {
    throw MakeError("diffusion sampling: ", k, " steps from step ", t_start,
                    " (expected 1 .. t_start + 1)");
  }
  std::vector<int> steps;
  for (int i = k; i >= 1; --i) {
    steps.push_back(static_cast<int>((static_cast<std::int64_t>(i) * (t_start + 1)) / k) - 1);
  }
  return steps;
}

torch::Tensor DdimStep(const NoiseSchedule& schedule, const torch::Tensor& x_t,
                       const torch::Tensor& eps, int t, int t_prev) {
  const double a_prev = schedule.alpha_bar(t_prev);
  return std::sqrt(a_prev) * PredictClean(schedule, x_t, eps, t) + std::sqrt(1.0 - a_prev) * eps;
}

torch::Tensor DdpmStep(const NoiseSchedule& schedule, const torch::Tensor& x_t,
                       const torch::Tensor& eps, int t, int t_prev, const torch::Tensor& z) {
  const double a = schedule.alpha_bar(t), a_prev = schedule.alpha_bar(t_prev);
  const double beta = 1.0 - a / a_prev;
  const torch::Tensor mean =
      std::sqrt(a_prev) * beta / (1.0 - a) * PredictClean(schedule, x_t, eps, t) +
      std::sqrt(1.0 - beta) * (1.0 - a_prev) / (1.0 - a) * x_t;
  const double variance = (1.0 - a_prev) / (1.0 - a) * beta;
  return variance > 0.0 ? mean + std::sqrt(variance) * z : mean;
}

Sampler ParseSampler(const std::string& name, const std::string& who) {
  if (name == "ddpm") return Sampler::kDdpm;
  if (name == "ddim") return Sampler::kDdim;
  throw MakeError(who, ": unknown sampler '", name, "' (ddpm | ddim)");
}

torch::Tensor Sample(Sampler sampler, const NoiseSchedule& schedule, const Denoiser& denoiser,
                     const torch::Tensor& x_start, int t_start, int k, std::uint64_t seed) {
  if (t_start < 0 || t_start >= schedule.steps()) {
    throw MakeError("diffusion sampling: start step ", t_start, " outside 0 .. ",
                    schedule.steps() - 1);
  }
  const std::vector<int> steps = SamplingSteps(t_start, k);
  torch::Generator generator = at::detail::createCPUGenerator(seed);
  torch::Tensor x = x_start;
  for (std::size_t i = 0; i < steps.size(); ++i) {
    const int t = steps[i];
    const int t_prev = i + 1 < steps.size() ? steps[i + 1] : -1;
    const torch::Tensor eps = denoiser(x, t);
    if (eps.sizes() != x.sizes()) {
      throw MakeError("diffusion sampling: the denoiser returned ", eps.sizes(), " for ",
                      x.sizes());
    }
    if (sampler == Sampler::kDdim) {
      x = DdimStep(schedule, x, eps, t, t_prev);
    } else {
      const torch::Tensor z =
          t_prev < 0 ? torch::zeros_like(x) : torch::randn(x.sizes(), generator, x.options());
      x = DdpmStep(schedule, x, eps, t, t_prev, z);
    }
  }
  return x;
}

double MinSnrWeight(const NoiseSchedule& schedule, int t, double gamma) {
  const double a = schedule.alpha_bar(t);
  const double snr = a / (1.0 - a);
  return std::min(snr, gamma) / snr;
}

torch::Tensor BridgeNoise(const torch::Tensor& x0, const torch::Tensor& y, const torch::Tensor& eps,
                          const std::vector<double>& s, double eta) {
  if (!x0.sizes().equals(y.sizes()) || !x0.sizes().equals(eps.sizes()) || x0.dim() < 1 ||
      static_cast<std::int64_t>(s.size()) != x0.size(0) || !(eta >= 0.0)) {
    throw MakeError(
        "bridge: x0, y and noise of one shape, a time per sample and eta >= 0 "
        "expected");
  }
  std::vector<float> a, b, c;
  for (double si : s) {
    if (!(si >= 0.0 && si <= 1.0)) throw MakeError("bridge: time ", si, " outside [0, 1]");
    a.push_back(static_cast<float>(1.0 - si)), b.push_back(static_cast<float>(si));
    c.push_back(static_cast<float>(eta * std::sqrt(si * (1.0 - si))));
  }
  std::vector<std::int64_t> shape(static_cast<std::size_t>(x0.dim()), 1);
  shape[0] = x0.size(0);
  auto column = [&](const std::vector<float>& v) {
    return torch::tensor(v).view(shape).to(x0.scalar_type());
  };
  return column(a) * x0 + column(b) * y + column(c) * eps;
}

torch::Tensor BridgeStep(const torch::Tensor& x_s, const torch::Tensor& x0_hat, double s,
                         double s_next, double eta, const torch::Tensor& z) {
  torch::Tensor next = x0_hat + (s_next / s) * (x_s - x0_hat);
  const double variance = eta * eta * s_next * (s - s_next) / s;
  return variance > 0.0 ? next + std::sqrt(variance) * z : next;
}

torch::Tensor SampleBridge(const BridgeDenoiser& denoiser, const torch::Tensor& y, int k,
                           double eta, std::uint64_t seed) {
  if (k < 1 || !(eta >= 0.0)) {
    throw MakeError("bridge sampling: ", k, " steps with eta ", eta,
                    " (expected k >= 1, eta >= 0)");
  }
  torch::Generator generator = at::detail::createCPUGenerator(seed);
  torch::Tensor x = y;
  for (int i = k; i >= 1; --i) {
    const double s = static_cast<double>(i) / k, s_next = static_cast<double>(i - 1) / k;
    const torch::Tensor x0_hat = denoiser(x, s);
    if (x0_hat.sizes() != x.sizes()) {
      throw MakeError("bridge sampling: the denoiser returned ", x0_hat.sizes(), " for ",
                      x.sizes());
    }
    if (i == 1) return x0_hat;
    const torch::Tensor z =
        eta > 0.0 ? torch::randn(x.sizes(), generator, x.options()) : torch::Tensor();
    x = BridgeStep(x, x0_hat, s, s_next, eta, z);
  }
  return x;
}

}  // namespace codiff::pipeline::tcm
