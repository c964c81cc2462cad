#pragma once
// The SUMO files a scenario needs — network and routes — generated with SUMO's own tools and cached
// by content hash (files.h), so that a repeated run starts at once.
//
//   network: netgenerate (grid | spider | random), netconvert (plain node/edge files) or the user's
//            .net.xml, validated by SUMO when it loads;
//   demand:  a vTypeDistribution of the scenario's vehicle mix, randomTrips.py trips, duarouter
//   routes.

#include <cstdint>
#include <string>
#include <vector>

#include "sim/scenario.h"

namespace codiff::sim {

struct SumoInputs {
  std::string net_file;
  std::string route_file;
  bool network_from_cache = false;
  bool routes_from_cache = false;
};

/// Builds (or finds in `cache_dir`) the network and routes of `scenario` for `seed`.
/// @throws codiff::Error naming the tool, its command and its last output lines if a tool fails.
SumoInputs PrepareSumoInputs(const Scenario& scenario, std::int64_t seed,
                             const std::string& cache_dir);

/// The vTypeDistribution "mix" of the scenario's vehicle classes, as a SUMO additional file.
std::string VehicleTypesXml(const VehicleMix& mix);

/// The sumo command line (without the binary) that runs `inputs` for the scenario and seed.
std::vector<std::string> SumoArguments(const Scenario& scenario, const SumoInputs& inputs,
                                       std::int64_t seed);

/// The first line of `sumo --version`: what generated files and cached frames depend on.
/// @throws codiff::Error if SUMO cannot be run.
const std::string& SumoVersion();

/// A sub-seed for one purpose ("network", "demand", "sumo", "agents"): SplitMix64 of both, so each
/// consumer gets an independent stream from the scenario's one seed. Fits in 31 bits for SUMO.
std::int64_t DeriveSeed(std::int64_t seed, const std::string& purpose);

}  // namespace codiff::sim
