#pragma once
// One `codiff run`: its flags, and the run itself without the printing, so that `codiff sweep`
// runs each of its jobs exactly as `codiff run` would run that scenario, seed and delay.

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/cooperative/tally.h"
#include "pipeline/evaluator.h"
#include "sim/attacker.h"

namespace codiff::tools {

struct RunFlags {
  std::string scenario;
  std::string weights;        ///< empty: the shipped weights (ShippedWeights())
  std::string early_weights;  ///< empty: the shipped early-fusion weights, if any
  std::vector<std::string>
      fusion_weights;  ///< METHOD=FILE; else models/fusion_METHOD.pt if shipped
  int frames = -1;
  std::int64_t seed = -1;
  std::vector<std::int64_t> seeds;
  std::vector<double> noise{0.0, 0.2, 0.4};
  double delay_ms = -1;
  double link_mbps = -1;  ///< the channel's link model, Mbit/s (-1: the scenario's; 0: none)
  std::vector<std::string> methods{"none", "late", "early"};
  std::vector<std::string> aligners{"none", "pcm"};
  int ego = 0;
  int scan_every = 1;
  double tau2 = -1;
  double tau1 = -1;
  int min_matches = -1;  ///< PCM's and RoCo's fewest matched objects (-1: the default)
  std::string edge_similarity;
  std::string similarity;  ///< PCM's similarity terms ("": the default, both)
  int threads = 2;
  std::vector<std::string> attacks;            ///< channel.attackers entries, as YAML flow mappings
  std::vector<sim::AttackerConfig> attackers;  ///< more, already parsed (a sweep's variant)
  std::string defence;         ///< pipeline::DefenceConfig::policy ("" = the default)
  std::string defence_config;  ///< a YAML mapping of pipeline::DefenceConfig
  std::string calibrate_at = "capture";
  std::string feature_frame = "ego";  ///< pipeline::CooperativeConfig::feature_frame
  std::string tcm_sampler;            ///< "": the weights'
  int tcm_steps = -1, tcm_start = -1;
  std::string tcm_base;  ///< codiff's base fusion: all | observed ("": the weights')
  std::string out;
};

struct RunOutcome {
  pipeline::CooperativeTally tally;
  pipeline::EvalOptions options;  ///< the report's (the detector's grid)
  std::string description;        ///< scenario, seeds, channel, weights: beside the numbers
  std::vector<std::pair<std::string, std::string>> settings;  ///< the effective configuration
  std::int64_t tcm_fallbacks = 0;  ///< codiff's frames that fell back to the base fusion
};

/// Loads the weights, simulates each seed's episode and runs the cooperative pipeline over it.
/// @throws codiff::Error on invalid flags, files or weights (before any episode runs).
RunOutcome ExecuteRun(const RunFlags& flags, bool progress_bars);

}  // namespace codiff::tools
