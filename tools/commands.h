#pragma once
// The subcommands of the `codiff` CLI. Each Add*Command registers its flags on the app and a
// callback that loads the config and calls the libraries; errors propagate as codiff::Error to
// main(), which prints them on one line and exits with 1.

#include <CLI/CLI.hpp>
#include <string>

#include "tools/shipped.h"  // the commands find shipped weights and scenarios with it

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
void AddDriveCommand(CLI::App* app);
void AddCacheCommand(CLI::App* app);

}  // namespace codiff::tools
