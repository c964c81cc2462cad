#pragma once
// The subcommands of the `codiff` CLI. Each Add*Command registers its flags on the app and a
// callback that loads the config and calls the libraries; errors propagate as codiff::Error to
// main(), which prints them on one line and exits with 1.

#include <CLI/CLI.hpp>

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

}  // namespace codiff::tools
