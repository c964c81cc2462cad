// codiff — a simulation-in-the-loop testbed for robust collaborative 3D object detection.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <string>

#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/memory.h"
#include "tools/commands.h"

namespace {

int Run(int argc, char** argv) {
  // Ctrl-C or a kill leaves no FILE.tmp.PID and no half-made cache entry behind.
  codiff::RemoveTemporariesOnSignal();
  CLI::App app{
      "codiff: SUMO traffic -> Embree LiDAR -> cooperative 3D detection under pose and time noise",
      "codiff"};
  app.require_subcommand(1);
  codiff::tools::AddTrafficCommand(&app);
  codiff::tools::AddScanCommand(&app);
  codiff::tools::AddSimulateCommand(&app);
  codiff::tools::AddDatasetCommand(&app);
  codiff::tools::AddEvalCommand(&app);
  codiff::tools::AddTrainCommand(&app);
  codiff::tools::AddDetectCommand(&app);
  codiff::tools::AddRunCommand(&app);
  codiff::tools::AddCalibBenchCommand(&app);
  codiff::tools::AddSweepCommand(&app);
  codiff::tools::AddPaperCommand(&app);
  codiff::tools::AddDriveCommand(&app);
  codiff::tools::AddCacheCommand(&app);
  // An unknown subcommand fails, with or without --help (CLI11 would print the top-level help
  // and exit 0 for "codiff NOSUCH --help").
  if (argc > 1 && argv[1][0] != '-') {
    std::string known;
    bool found = false;
    for (const CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) {
      known += (known.empty() ? "" : ", ") + sub->get_name();
      found |= sub->get_name() == argv[1];
    }
    if (!found) {
      std::fprintf(stderr, "codiff: error: unknown subcommand '%s' (expected one of %s)\n", argv[1],
                   known.c_str());
      return 1;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // Help (exit code 0) prints as CLI11 does; a bad flag is one line, like every other error:
    // "codiff: error: --frames: expected an integer >= 1, got 0".
    if (e.get_exit_code() == 0 || e.get_name() == "RuntimeError") return app.exit(e);
    std::fprintf(stderr, "codiff: error: %s\n", e.what());
    return e.get_exit_code();
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  codiff::RetainLargeAllocations();
  try {
    return Run(argc, argv);
  } catch (const codiff::Error& e) {
    std::fprintf(stderr, "codiff: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "codiff: internal error: %s\n", e.what());
    return 2;
  } catch (...) {
    std::fprintf(stderr, "codiff: internal error: unknown exception\n");
    return 2;
  }
}
