// Where the shipped detector weights are, independent of the working directory.
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "sim/base/error.h"
#include "tools/shipped.h"

namespace codiff::tools {

namespace fs = std::filesystem;

namespace {

// `folder` is "models" or "scenarios".
std::vector<fs::path> Candidates(const std::string& name, const std::string& folder = "models") {
  std::vector<fs::path> candidates;
  const char* dir = std::getenv("CODIFF_MODELS_DIR");
  if (folder == "models" && dir != nullptr && *dir != '\0') {
    // The user's models, and only those: a weights file missing there is not taken from
    // elsewhere, and a folder that is not there is an error, not a silent fallback.
    std::error_code error;
    if (!fs::is_directory(dir, error)) {
      throw MakeError("CODIFF_MODELS_DIR: '", dir, "' is not a folder");
    }
    return {fs::path(dir) / name};
  }
  std::error_code error;
  const fs::path exe = fs::read_symlink("/proc/self/exe", error);
  if (!error) {
    // A build tree inside the checkout (build/codiff, build/bench/fusion_bench), then an
    // install prefix (bin/codiff).
    const fs::path up = exe.parent_path().parent_path();
    candidates.push_back(up / folder / name);
    if (exe.parent_path().filename() == "bench")
      candidates.push_back(up.parent_path() / folder / name);
    candidates.push_back(up / "share" / "codiff" / folder / name);
  }
  candidates.push_back(fs::path(CODIFF_SOURCE_DIR) / folder / name);  // the checkout it came from
  return candidates;
}

}  // namespace

std::string FindShippedWeights(const std::string& name) {
  std::error_code error;
  for (const fs::path& path : Candidates(name)) {
    if (fs::is_regular_file(path, error)) return path.lexically_normal().string();
  }
  return "";
}

std::string ShippedScenario(const std::string& name) {
  std::error_code error;
  std::string tried;
  for (const fs::path& path : Candidates(name, "scenarios")) {
    if (fs::is_regular_file(path, error)) return path.lexically_normal().string();
    tried += (tried.empty() ? "" : ", ") + path.string();
  }
  throw MakeError("the shipped scenario ", name, " is in none of: ", tried);
}

std::string ShippedWeights() {
  const std::string name = "pointpillars_cpu.pt";
  if (std::string found = FindShippedWeights(name); !found.empty()) return found;
  const std::vector<fs::path> candidates = Candidates(name);
  std::string tried;
  for (const fs::path& path : candidates) tried += (tried.empty() ? "" : ", ") + path.string();
  throw MakeError("--weights: not given, and the shipped weights are not in any of: ", tried,
                  " (set CODIFF_MODELS_DIR or pass --weights FILE)");
}

std::string ShippedWeightsForRun(const std::string& name) {
  return name == "pointpillars_cpu.pt" ? ShippedWeights() : FindShippedWeights(name);
}

std::string WeightsOrShipped(const std::string& weights) {
  return weights.empty() ? ShippedWeights() : weights;
}

}  // namespace codiff::tools
