#include "pipeline/run/run_spec.h"

#include <algorithm>
#include <filesystem>

#include "pipeline/cooperative/methods.h"
#include "pipeline/cooperative/torchscript_method.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/tcm/tcm_config.h"
#include "sim/base/error.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

namespace fs = std::filesystem;

bool AttacksEgo(const sim::AttackerConfig& attacker, int ego) {
  return std::count(attacker.agents.begin(), attacker.agents.end(), ego) > 0;
}

void CheckSeeds(const std::vector<std::int64_t>& seeds, const std::string& what) {
  for (std::size_t i = 0; i < seeds.size(); ++i) {
    if (seeds[i] < 0) throw MakeError(what, ": expected seeds >= 0, got ", seeds[i]);
    if (std::count(seeds.begin(), seeds.begin() + static_cast<std::ptrdiff_t>(i), seeds[i]) > 0) {
      throw MakeError(what, ": seed ", seeds[i], " given twice (one episode per seed)");
    }
  }
}

void CheckDelayShorterThanRun(double delay_ms, int frames, const std::string& what) {
  const double run_ms = 100.0 * frames;
  if (!(delay_ms < run_ms)) {
    throw MakeError(what, ": expected less than the run's ", frames, " frames x 100 ms = ", run_ms,
                    " ms, got ", delay_ms, " ms");
  }
}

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

// Throws "<where key>: <message>".
struct Failer {
  const SpecSource& where;
  void operator()(const std::string& key, const std::string& message) const {
    throw MakeError(where(key), ": ", message);
  }
};

// The episodes and the channel's overrides.
void ValidateEpisodes(const RunSpec& s, const Failer& fail) {
  if (s.frames && *s.frames < 1) fail("frames", "expected >= 1, got " + std::to_string(*s.frames));
  if (s.scan_every < 1) fail("scan_every", "expected >= 1, got " + std::to_string(s.scan_every));
  if (s.threads < 1 || s.threads > 64) {
    fail("threads", "expected 1..64, got " + std::to_string(s.threads));
  }
  CheckSeeds(s.seeds, fail.where("seeds"));
  if (s.delay_ms && !(*s.delay_ms >= 0)) fail("delay_ms", "expected a number >= 0");
  if (s.link_mbps && !sim::ChannelConfig::ValidLinkMbps(*s.link_mbps)) {
    fail("link_mbps", std::string("expected ") + sim::ChannelConfig::kLinkMbpsExpected);
  }
}

// The weights files: there, and fusion weights for feature methods.
void ValidateModels(const ModelFiles& models, const Failer& fail) {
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
}

// codiff's run-time settings, as TcmConfig::Validate checks them; what depends on the weights
// (t_start below their T, k up to t_start + 1 when only one is given) is checked when they load.
void ValidateTcm(const TcmSettings& tcm, const Failer& fail) {
  const auto one_of = [&fail](const std::optional<std::string>& value, const char* key,
                              const std::vector<std::string>& names) {
    if (value && std::find(names.begin(), names.end(), *value) == names.end()) {
      fail(key, "expected " + tcm::Listed(names) + ", got '" + *value + "'");
    }
  };
  one_of(tcm.sampler, "tcm_sampler", tcm::Samplers());
  one_of(tcm.base, "tcm_base", tcm::BaseFusions());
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
}

// An attacker on the ego changes nothing (RunSpec::attackers).
void ValidateAttackers(const RunSpec& s, const Failer& fail) {
  for (const sim::AttackerConfig& a : s.attackers) {
    if (AttacksEgo(a, s.cooperative.ego)) {
      fail("attackers",
           "agent " + std::to_string(s.cooperative.ego) + " is the ego, " + kEgoIsNoSender);
    }
  }
}

// A setting none of the run's methods or aligners reads is a mistake, not a choice.
void ValidateReaders(const RunSpec& s, const SpecSource& where, const Failer& fail) {
  const std::vector<std::string>& methods = s.cooperative.methods;
  if (s.tcm.sampling() && std::none_of(methods.begin(), methods.end(), fusion::SamplesTcm)) {
    const char* key = s.tcm.sampler ? "tcm_sampler" : s.tcm.steps ? "tcm_steps" : "tcm_start";
    fail(key,
         "read by codiff and codiff-latent only, and " + where.name("methods") + " has neither");
  }
  if (s.tcm.base && std::none_of(methods.begin(), methods.end(), fusion::UsesTcm)) {
    fail("tcm_base", "read by codiff, codiff-latent and codiff-base only, and " +
                         where.name("methods") + " has none of them");
  }
  const std::vector<calib::AlignerKind>& aligners = s.cooperative.aligners;
  const bool pcm = Has(aligners, calib::AlignerKind::kPcm);
  const calib::CalibrationConfig& c = s.cooperative.calibration;
  const calib::CalibrationConfig defaults;
  if (!pcm && !Has(aligners, calib::AlignerKind::kRoCo)) {
    for (const auto& [key, set] : {std::pair<const char*, bool>{"tau2", c.tau2 != defaults.tau2},
                                   {"min_matches", c.min_matches != defaults.min_matches}}) {
      if (set) {
        fail(key, "read by pcm and roco only, and " + where.name("aligners") + " has neither");
      }
    }
  }
  if (pcm) return;
  for (const auto& [key, set] :
       {std::pair<const char*, bool>{"tau1", c.tau1 != defaults.tau1},
        {"similarity", c.similarity != defaults.similarity},
        {"edge_similarity", c.edge_similarity != defaults.edge_similarity}}) {
    if (set) fail(key, "read by pcm only, and " + where.name("aligners") + " has no pcm");
  }
}

}  // namespace

void RunSpec::Validate(const SpecSource& where) const {
  const Failer fail{where};
  // "mine=mine.pt" is loaded and registered as "mine" here, where every spec enters, so that a
  // file that is not a method is refused before any episode.
  CooperativeConfig named = cooperative;
  named.methods = ResolveMethodFiles(cooperative.methods, where("methods"));
  named.Validate(where.source);
  ValidateEpisodes(*this, fail);
  ValidateModels(models, fail);
  ValidateTcm(tcm, fail);
  ValidateAttackers(*this, fail);
  ValidateReaders(*this, where, fail);
}

}  // namespace codiff::pipeline
