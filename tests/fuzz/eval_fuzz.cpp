// libFuzzer target: `codiff eval` input -> pipeline::ParseEvalJson, then the evaluator on what it
// accepted. The input is the ground-truth JSON, optionally followed by a NUL byte and the
// detections JSON (without one the detections are empty).

#include <cmath>

#include "pipeline/evaluator.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace codiff::pipeline;
  return codiff::fuzz::RunParser(data, size, "fuzz_", [](const std::string& text) {
    const std::size_t nul = text.find('\0');
    const std::string gt = text.substr(0, nul);
    const std::string det = nul == std::string::npos ? "{\"frames\": []}" : text.substr(nul + 1);
    const std::vector<EvalFrame> frames = ParseEvalJson(det, "fuzz_det.json", gt, "fuzz_gt.json");
    for (const std::string sorting : {"global", "local"}) {
      EvalOptions options;
      options.sorting = sorting;
      options.invisible = sorting == "global" ? "drop" : "ignore";
      for (const ApRow& row : Evaluate(frames, options).rows) {
        // No AP exactly where there is no ground truth; otherwise one in [0, 1].
        codiff::fuzz::Check(row.ap.has_value() == (row.ground_truth > 0), "AP iff ground truth");
        codiff::fuzz::Check(
            !row.ap || (std::isfinite(*row.ap) && *row.ap >= 0.0 && *row.ap <= 1.0 + 1e-9),
            "AP in [0, 1]");
        codiff::fuzz::Check(row.true_positives <= row.detections, "TP <= detections");
      }
    }
  });
}
