#include "pipeline/run/run_spec.h"

#include <algorithm>
#include <filesystem>

#include "pipeline/cooperative/methods.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/tcm/tcm_config.h"
#include "sim/error.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

namespace fs = std::filesystem;

std::string SpecSource::operator()(const std::string& key) const {
  return field_prefix + name(key);
}

SpecSource SpecSource::Yaml(const std::string& file, const std::string& prefix) {
  SpecSource s;
  s.source = prefix.empty() ? file : file + ": field '" + prefix + "'";
  s.field_prefix = file + ": field ";
  s.name = [prefix](const std::string& key) {
    return "'" + (prefix.empty() ? key : prefix + "." + key) + "'";
  };
  return s;
}

namespace {

bool Has(const std::vector<calib::AlignerKind>& kinds, calib::AlignerKind kind) {
  return std::find(kinds.begin(), kinds.end(), kind) != kinds.end();
}

}  // namespace

void RunSpec::Validate(const SpecSource& where) const {
  const auto fail = [&where](const std::string& key, const std::string& message) {
    throw MakeError(where(key), ": ", message);
  };
  cooperative.Validate(where.source);
  if (frames && *frames < 1) fail("frames", "expected >= 1, got " + std::to_string(*frames));
  if (scan_every < 1) fail("scan_every", "expected >= 1, got " + std::to_string(scan_every));
  if (threads < 1 || threads > 64) {
    fail("threads", "expected 1..64, got " + std::to_string(threads));
  }
  for (std::size_t i = 0; i < seeds.size(); ++i) {
    if (seeds[i] < 0) fail("seeds", "expected seeds >= 0, got " + std::to_string(seeds[i]));
    if (std::count(seeds.begin(), seeds.begin() + i, seeds[i]) > 0) {
      fail("seeds", "seed " + std::to_string(seeds[i]) + " given twice (one episode per seed)");
    }
  }
  if (delay_ms && !(*delay_ms >= 0)) fail("delay_ms", "expected a number >= 0");
  if (link_mbps && !sim::ChannelConfig::ValidLinkMbps(*link_mbps)) {
    fail("link_mbps", std::string("expected ") + sim::ChannelConfig::kLinkMbpsExpected);
  }
  if (!models.detector.empty() && !fs::is_regular_file(models.detector)) {
    fail("weights", "no file '" + models.detector + "'");
  }
  if (!models.early.empty() && !fs::is_regular_file(models.early)) {
    fail("early_weights", "no file '" + models.early + "'");
  }
  for (const auto& [method, file] : models.fusion) {
    const MethodInfo* info = FindCooperativeMethod(method);
    if (info == nullptr || info->message != MessageKind::kFeatures) {
      fail("fusion_weights." + method, "not a feature method");
    }
    if (!fs::is_regular_file(file)) fail("fusion_weights." + method, "no file '" + file + "'");
  }
  // codiff's run-time settings, as TcmConfig::Validate checks them; what depends on the weights
  // (t_start below their T, k up to t_start + 1 when only one is given) is checked when they load.
  if (tcm.sampler) {
    const std::vector<std::string>& samplers = tcm::Samplers();
    if (std::find(samplers.begin(), samplers.end(), *tcm.sampler) == samplers.end()) {
      fail("tcm_sampler", "expected " + tcm::Listed(samplers) + ", got '" + *tcm.sampler + "'");
    }
  }
  if (tcm.steps && *tcm.steps < 1) {
    fail("tcm_steps", "expected >= 1, got " + std::to_string(*tcm.steps));
  }
  if (tcm.start && *tcm.start < 0) {
    fail("tcm_start", "expected >= 0, got " + std::to_string(*tcm.start));
  }
  if (tcm.steps && tcm.start && *tcm.steps > *tcm.start + 1) {
    fail("tcm_steps", "expected 1 .. tcm_start + 1 = " + std::to_string(*tcm.start + 1) + ", got " +
                          std::to_string(*tcm.steps));
  }
  if (tcm.base) {
    const std::vector<std::string>& bases = tcm::BaseFusions();
    if (std::find(bases.begin(), bases.end(), *tcm.base) == bases.end()) {
      fail("tcm_base", "expected " + tcm::Listed(bases) + ", got '" + *tcm.base + "'");
    }
  }
  // A setting none of the run's methods or aligners reads is a mistake, not a choice.
  const std::vector<std::string>& methods = cooperative.methods;
  if (tcm.sampling() && std::none_of(methods.begin(), methods.end(), fusion::SamplesTcm)) {
    const char* key = tcm.sampler ? "tcm_sampler" : tcm.steps ? "tcm_steps" : "tcm_start";
    fail(key,
         "read by codiff and codiff-latent only, and " + where.name("methods") + " has neither");
  }
  if (tcm.base && std::none_of(methods.begin(), methods.end(), fusion::UsesTcm)) {
    fail("tcm_base", "read by codiff, codiff-latent and codiff-base only, and " +
                         where.name("methods") + " has none of them");
  }
  const std::vector<calib::AlignerKind>& aligners = cooperative.aligners;
  const bool pcm = Has(aligners, calib::AlignerKind::kPcm);
  const calib::CalibrationConfig& c = cooperative.calibration;
  const calib::CalibrationConfig defaults;
  if (!pcm && !Has(aligners, calib::AlignerKind::kRoCo)) {
    for (const auto& [key, set] : {std::pair<const char*, bool>{"tau2", c.tau2 != defaults.tau2},
                                   {"min_matches", c.min_matches != defaults.min_matches}}) {
      if (set) {
        fail(key, "read by pcm and roco only, and " + where.name("aligners") + " has neither");
      }
    }
  }
  if (!pcm) {
    for (const auto& [key, set] :
         {std::pair<const char*, bool>{"tau1", c.tau1 != defaults.tau1},
          {"similarity", c.similarity != defaults.similarity},
          {"edge_similarity", c.edge_similarity != defaults.edge_similarity}}) {
      if (set) fail(key, "read by pcm only, and " + where.name("aligners") + " has no pcm");
    }
  }
}

}  // namespace codiff::pipeline
