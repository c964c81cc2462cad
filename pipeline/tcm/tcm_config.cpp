#include "pipeline/tcm/tcm_config.h"

#include <algorithm>

#include "sim/base/error.h"

namespace codiff::pipeline::tcm {

namespace {

bool OneOf(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

}  // namespace

const std::vector<std::string>& ConditionModes() {
  static const std::vector<std::string> kModes{"none", "add", "concat", "meta"};
  return kModes;
}

const std::vector<std::string>& Processes() {
  static const std::vector<std::string> kProcesses{"ddpm", "bridge", "regressor"};
  return kProcesses;
}

const std::vector<std::string>& TcmTargets() {
  static const std::vector<std::string> kTargets{"fused", "truth"};
  return kTargets;
}

const std::vector<std::string>& NoisedFrom() {
  static const std::vector<std::string> kNoisedFrom{"target", "base"};
  return kNoisedFrom;
}

std::string Listed(const std::vector<std::string>& names) {
  std::string text;
  for (const std::string& n : names) text += (text.empty() ? "" : " | ") + n;
  return text;
}

const std::vector<std::string>& Samplers() {
  static const std::vector<std::string> kSamplers{"ddim", "ddpm"};
  return kSamplers;
}

const std::vector<std::string>& BaseFusions() {
  static const std::vector<std::string> kBases{"all", "observed"};
  return kBases;
}

const std::vector<std::string>& DecodeModes() {
  static const std::vector<std::string> kModes{"full", "residual"};
  return kModes;
}

void TcmConfig::Validate(const std::string& source, int channels) const {
  auto require = [&](bool ok, const char* field, const std::string& expectation) {
    if (!ok) throw MakeError(source, ": detector field 'tcm.", field, "': expected ", expectation);
  };
  require(
      compression_rate >= 1 && channels % compression_rate == 0 && channels / compression_rate >= 1,
      "compression_rate",
      "a divisor of the feature map's " + std::to_string(channels) + " channels");
  require(OneOf(ConditionModes(), condition), "condition", Listed(ConditionModes()));
  require(slots >= 1 && slots <= 16, "slots", "1..16");
  require(width >= 4 && width <= 256 && width % 4 == 0, "width", "a multiple of 4 in 4..256");
  require(schedule == "linear" || schedule == "cosine", "schedule", "linear | cosine");
  require(timesteps >= 1 && timesteps <= 10000, "timesteps", "1..10000");
  require(start_step >= 0 && start_step < timesteps, "start_step", "0 .. timesteps - 1");
  require(OneOf(Samplers(), sampler), "sampler", Listed(Samplers()));
  require(sampling_steps >= 1 && sampling_steps <= start_step + 1, "sampling_steps",
          "1 .. start_step + 1");
  require(OneOf(TcmTargets(), target), "target", Listed(TcmTargets()));
  require(OneOf(NoisedFrom(), noised_from), "noised_from", Listed(NoisedFrom()));
  require(OneOf(DecodeModes(), decode), "decode", Listed(DecodeModes()));
  require(OneOf(BaseFusions(), base), "base", Listed(BaseFusions()));
  require(OneOf(Processes(), process), "process", Listed(Processes()));
  require(process != "regressor" || sampling_steps == 1, "sampling_steps",
          "1 with process regressor (one deterministic call)");
  require(bridge_noise >= 0 && bridge_noise <= 4, "bridge_noise", "0..4");
  require(x0_loss == "latent" || x0_loss == "decoded", "x0_loss", "latent | decoded");
  require(min_snr_gamma >= 0 && min_snr_gamma <= 1000, "min_snr_gamma", "0..1000");
  require(detection_weight >= 0 && detection_weight <= 100, "detection_weight", "0..100");
}

}  // namespace codiff::pipeline::tcm
