#pragma once
// Where the shipped weights (models/) and scenarios (scenarios/) are, independent of the working
// directory: for the codiff CLI and the benchmark programs alike (library codiff_shipped).

#include <string>

namespace codiff::tools {

/// The shipped detector weights (models/pointpillars_cpu.pt), found in $CODIFF_MODELS_DIR when it
/// is set (there alone), else in the executable's checkout (an ancestor of its folder:
/// build/codiff, build/bench/X) or install prefix, or the checkout it was built from — never from
/// the working directory.
/// @throws codiff::Error listing the places tried, or for a CODIFF_MODELS_DIR that is no folder.
std::string ShippedWeights();
/// The shipped weights file `name` (e.g. "pointpillars_early.pt"), or "" if none is found.
/// @throws codiff::Error for a CODIFF_MODELS_DIR that is no folder.
std::string FindShippedWeights(const std::string& name);

/// The shipped scenario file `name` (e.g. "intersection.yaml"), found as the shipped weights are.
/// @throws codiff::Error listing the places tried.
std::string ShippedScenario(const std::string& name);

/// The shipped weights file `name` as a run looks for it (pipeline::RunOptions::find_shipped):
/// the detector's (pointpillars_cpu.pt) must be found (ShippedWeights), any other may be absent
/// (""). For `codiff run`, `codiff sweep` and the Python module's Study alike.
std::string ShippedWeightsForRun(const std::string& name);
/// `weights` when a user gave one, else ShippedWeights().
std::string WeightsOrShipped(const std::string& weights);

}  // namespace codiff::tools
