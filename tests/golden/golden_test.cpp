// Every cell of a small `codiff run` and a small `codiff sweep`, as recorded before the run
// specification was moved into the library (tests/golden/expected/, golden_support.h). The
// weights and the scenario are copies kept here, so a new models/ does not move them; a change
// that means to move a number records the golden anew in a commit of its own and says why.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "golden_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"

namespace codiff {
namespace {

namespace fs = std::filesystem;

const std::string kModels = golden::kGoldenDir + "/models";
const std::string kScenario = golden::kGoldenDir + "/intersection.yaml";

// Every method family (boxes, points, maps, the TCM and its ablation, motion compensation),
// with and without PCM, without and with pose noise, 100 ms delay: the delay paths run too.
TEST(GoldenRun, EveryCellOfTheSmallRunIsAsRecorded) {
  const std::string out = testing_cli::TempIn("golden_test", "run");
  const ProcessResult r = RunProcess({testing_cli::Codiff(),
                                      "run",
                                      kScenario,
                                      "--seed",
                                      "3",
                                      "--frames",
                                      "15",
                                      "--scan-every",
                                      "5",
                                      "--threads",
                                      "2",
                                      "--noise",
                                      "0,0.4",
                                      "--delay",
                                      "100",
                                      "--methods",
                                      "none,late,late-mc,early,fcooper,attfuse,codiff,codiff-base",
                                      "--aligners",
                                      "none,pcm",
                                      "--weights",
                                      kModels + "/pointpillars_cpu.pt",
                                      "--early-weights",
                                      kModels + "/pointpillars_early.pt",
                                      "--fusion-weights",
                                      "fcooper=" + kModels + "/fusion_fcooper.pt",
                                      "--fusion-weights",
                                      "attfuse=" + kModels + "/fusion_attfuse.pt",
                                      "--fusion-weights",
                                      "codiff=" + kModels + "/fusion_codiff.pt",
                                      "--out",
                                      out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json report = nlohmann::json::parse(ReadFileOrThrow(out + ".json"));
  nlohmann::json cells;
  for (const char* key : {"frames", "episodes", "rows", "comparisons", "standings"}) {
    if (report.contains(key)) cells[key] = report[key];
  }
  golden::CompareWithGolden("run.json", cells);
}

// Two seeds pooled (episode-bootstrap intervals, standings) and variants that change PCM, the
// sampler, the channel (an attacker, a link) and the frame maps are encoded in.
TEST(GoldenSweep, EveryCellOfTheSmallSweepIsAsRecorded) {
  const std::string file = testing_cli::TempIn("golden_test", "sweep.yaml");
  WriteFileAtomically(
      file, "scenarios: [" + kScenario +
                "]\n"
                "seeds: [3, 4]\nnoise: [0.4]\ndelays_ms: [100]\n"
                "methods: [none, late, fcooper, codiff]\naligners: [pcm]\n"
                "frames: 11\nscan_every: 5\nthreads: 2\n"
                "weights: " +
                kModels + "/pointpillars_cpu.pt\nfusion_weights: {fcooper: " + kModels +
                "/fusion_fcooper.pt, codiff: " + kModels +
                "/fusion_codiff.pt}\n"
                "variants:\n"
                "  - {name: plain}\n"
                "  - {name: pcm_k2, tau2: 3, min_matches: 4, similarity: edge, tcm_steps: 2}\n"
                "  - {name: ghost_link, attackers: [{agents: [1], kind: ghost, count: 5}], "
                "link_mbps: 1000, feature_frame: sender}\n");
  const std::string out = testing_cli::TempIn("golden_test", "sweep");
  fs::remove_all(out);
  const ProcessResult r = RunProcess({testing_cli::Codiff(), "sweep", file, "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  golden::CompareTextWithGolden("sweep.csv", ReadFileOrThrow(out + "/sweep.csv"));
  const nlohmann::json merged = nlohmann::json::parse(ReadFileOrThrow(out + "/sweep.json"));
  nlohmann::json cells = nlohmann::json::array();
  for (const nlohmann::json& group : merged["groups"]) {
    nlohmann::json g;
    g["variant"] = group.value("variant", "");
    for (const char* key : {"frames", "episodes", "rows", "comparisons", "standings"}) {
      if (group["report"].contains(key)) g[key] = group["report"][key];
    }
    cells.push_back(g);
  }
  golden::CompareWithGolden("sweep.json", cells);
}

}  // namespace
}  // namespace codiff
