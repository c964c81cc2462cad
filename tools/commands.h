#pragma once
// The subcommands of the `codiff` CLI. Each Add*Command registers its flags on the app and a
// callback that loads the config and calls the libraries; errors propagate as codiff::Error to
// main(), which prints them on one line and exits with 1.

#include <CLI/CLI.hpp>
#include <string>

namespace codiff::tools {

void AddTrafficCommand(CLI::App* app);
void AddScanCommand(CLI::App* app);
void AddSimulateCommand(CLI::App* app);
void AddDatasetCommand(CLI::App* app);
void AddEvalCommand(CLI::App* app);
void AddTrainCommand(CLI::App* app);
void AddDetectCommand(CLI::App* app);
void AddRunCommand(CLI::App* app);
void AddCalibBenchCommand(CLI::App* app);
void AddSweepCommand(CLI::App* app);
void AddPaperCommand(CLI::App* app);

/// The shipped detector weights (models/pointpillars_cpu.pt), found from $CODIFF_MODELS_DIR, the
/// executable's checkout or install prefix, or the checkout it was built from — never from the
/// working directory. @throws codiff::Error listing the places tried.
std::string ShippedWeights();
/// The shipped weights file `name` (e.g. "pointpillars_early.pt"), or "" if none is found.
std::string FindShippedWeights(const std::string& name);

/// The shipped scenario file `name` (e.g. "intersection.yaml"), found as the shipped weights are.
/// @throws codiff::Error listing the places tried.
std::string ShippedScenario(const std::string& name);

/// `weights` when a user gave one, else ShippedWeights().
std::string WeightsOrShipped(const std::string& weights);

}  // namespace codiff::tools
