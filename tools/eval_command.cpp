// codiff eval --detections FILE --gt FILE [--sorting global|local] [--invisible drop|ignore]
//             [--range x0,y0,x1,y1]
//             [--baseline FILE] [--out PREFIX]
// Scores saved detections (ours or another tool's) against ground truth: AP@0.3/0.5/0.7 overall
// and by distance, as a table, and as PREFIX.json / PREFIX.csv; heading errors and recall by
// class; episode-bootstrap intervals (episodes: frame ids "EPISODE:TICK"), and with --baseline
// (another method's detections on the same frames) the AP differences and their intervals.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "pipeline/evaluator.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "tools/commands.h"
#include "tools/flags.h"

namespace codiff::tools {

namespace {

namespace fs = std::filesystem;

struct EvalFlags {
  std::string detections;
  std::string ground_truth;
  std::string sorting = "global";
  std::string invisible = "drop";
  std::vector<double> range;
  std::string baseline;
  std::string out;
};

void RunEval(const EvalFlags& flags) {
  if (!flags.out.empty() && (flags.out.back() == '/' || fs::is_directory(flags.out))) {
    throw MakeError(
        "--out: expected a file prefix (writes PREFIX.json and PREFIX.csv), got the "
        "folder '",
        flags.out, "'");
  }
  const std::vector<double>& r = flags.range;
  if (!r.empty() && !(std::isfinite(r[0]) && std::isfinite(r[1]) && std::isfinite(r[2]) &&
                      std::isfinite(r[3]) && r[0] < r[2] && r[1] < r[3])) {
    throw MakeError(
        "--range: expected finite x_min y_min x_max y_max with x_min < x_max and "
        "y_min < y_max, got ",
        r[0], " ", r[1], " ", r[2], " ", r[3]);
  }
  pipeline::EvalOptions options;
  options.sorting = flags.sorting;
  options.invisible = flags.invisible;
  if (!r.empty()) options.range = pipeline::BevRange{r[0], r[1], r[2], r[3]};
  const std::vector<pipeline::EvalFrame> frames =
      pipeline::ReadEvalFiles(flags.detections, flags.ground_truth);
  const pipeline::EvalResult result = pipeline::Evaluate(frames, options);
  std::printf("%s", result.Table().c_str());
  std::printf("%s", pipeline::BoxQualityTable(pipeline::MeasureBoxErrors(frames, 0.5, options),
                                              pipeline::RecallByClass(frames, 0.5, 0.3, options))
                        .c_str());
  const std::vector<double>& ious = options.iou_thresholds;
  std::printf(
      "%s", pipeline::BootstrapTable(ious, pipeline::BootstrapAps(frames, options), false).c_str());
  if (!flags.baseline.empty()) {
    const std::vector<pipeline::EvalFrame> baseline =
        pipeline::ReadEvalFiles(flags.baseline, flags.ground_truth);
    std::printf("baseline %s: AP@0.5 %.3f, AP@0.7 %.3f\n", flags.baseline.c_str(),
                pipeline::Evaluate(baseline, options).Ap(0.5),
                pipeline::Evaluate(baseline, options).Ap(0.7));
    std::printf("%s", pipeline::BootstrapTable(
                          ious, pipeline::BootstrapAps(frames, options, &baseline), true)
                          .c_str());
  }
  if (!flags.out.empty()) {
    WriteFileAtomically(flags.out + ".json", result.Json());
    WriteFileAtomically(flags.out + ".csv", result.Csv());
    std::printf("wrote %s.json and %s.csv\n", flags.out.c_str(), flags.out.c_str());
  }
}

}  // namespace

void AddEvalCommand(CLI::App* app) {
  auto flags = std::make_shared<EvalFlags>();
  CLI::App* cmd = app->add_subcommand("eval", "Score saved detections against ground truth (AP)");
  cmd->add_option("--detections", flags->detections, "detections JSON")->required();
  cmd->add_option("--gt", flags->ground_truth, "ground-truth JSON")->required();
  cmd->add_option("--sorting", flags->sorting, "global (CoAlign/HEAL) | local (OpenCOOD default)")
      ->check(OneOf({"global", "local"}));
  cmd->add_option("--invisible", flags->invisible,
                  "ground truth with visible=false: drop (OpenCOOD) | ignore (don't care)")
      ->check(OneOf({"drop", "ignore"}));
  cmd->add_option("--range", flags->range, "BEV range x_min y_min x_max y_max (ego frame)")
      ->expected(4);
  cmd->add_option("--baseline", flags->baseline,
                  "another method's detections on the same frames: AP differences with "
                  "episode-bootstrap intervals");
  cmd->add_option("--out", flags->out, "write PREFIX.json and PREFIX.csv");
  cmd->callback([flags] { RunEval(*flags); });
}

}  // namespace codiff::tools
