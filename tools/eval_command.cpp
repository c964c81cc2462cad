// codiff eval --detections FILE --gt FILE | --opencood NPY_DIR --dataset SPLIT_DIR
//             [--sorting global|local] [--invisible drop|ignore] [--range x0,y0,x1,y1]
//             [--baseline FILE] [--out PREFIX]
// Scores saved detections (ours or another tool's) against ground truth: AP@0.3/0.5/0.7 overall
// and by distance, as a table, and as PREFIX.json / PREFIX.csv; heading errors and recall by
// class; episode-bootstrap intervals (episodes: frame ids "EPISODE:TICK"), and with --baseline
// (another method's detections on the same frames) the AP differences and their intervals, over
// the frames both detections files list (what is left out is said on stderr and in PREFIX.json's
// "baseline"). With --opencood, the detections are what OpenCOOD's inference saved (--save_npy)
// on the dataset split SPLIT_DIR, scored against the testbed's ground truth of each sample's
// frame (pipeline/opencood_results.h; docs/opencood.md).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "pipeline/evaluator.h"
#include "pipeline/opencood_results.h"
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
  std::string opencood;  ///< OpenCOOD's npy folder
  std::string dataset;   ///< the split folder it ran on
};

// The frames of the comparison with --baseline: those both detections files list. Every file
// reads as every frame of the ground truth, one it does not list with no detections, so a frame
// only one file lists would count as all missed by the other method: a difference of the files,
// not of the methods.
struct PairedFrames {
  std::vector<pipeline::EvalFrame> frames, baseline;
  std::string note;  ///< what was left out, "" when nothing was
  std::size_t missing_from_baseline = 0, missing_from_detections = 0, in_neither = 0;
};

// Reads the baseline and pairs its frames with `frames` (read from the same ground truth, so
// the same frames in the same order), saying on stderr what is left out.
// @throws codiff::Error when no frame is in both files.
PairedFrames PairWithBaseline(const EvalFlags& flags,
                              const std::vector<pipeline::EvalFrame>& frames,
                              const std::set<std::string>& listed) {
  std::set<std::string> baseline_listed;
  const std::vector<pipeline::EvalFrame> baseline =
      pipeline::ReadEvalFiles(flags.baseline, flags.ground_truth, &baseline_listed);
  PairedFrames p;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const bool here = listed.count(frames[i].id) > 0;
    const bool there = baseline_listed.count(baseline[i].id) > 0;
    if (here && there) {
      p.frames.push_back(frames[i]);
      p.baseline.push_back(baseline[i]);
    }
    p.missing_from_baseline += here && !there;
    p.missing_from_detections += there && !here;
    p.in_neither += !here && !there;
  }
  if (p.frames.empty()) {
    throw MakeError("--baseline: no frame is in both ", flags.detections, " (", listed.size(),
                    " frames) and ", flags.baseline, " (", baseline_listed.size(),
                    " frames): a paired comparison needs frames both have");
  }
  if (p.frames.size() < frames.size()) {
    p.note = std::to_string(p.missing_from_baseline) + " frames of " + flags.detections +
             " are missing from " + flags.baseline + " and " +
             std::to_string(p.missing_from_detections) + " of the baseline's from the detections" +
             (p.in_neither > 0 ? " (" + std::to_string(p.in_neither) + " in neither)" : "") +
             "; the baseline's AP and the paired differences and intervals use only the " +
             std::to_string(p.frames.size()) + " frames both have";
    std::fprintf(stderr, "codiff: --baseline: %s\n", p.note.c_str());
  }
  return p;
}

// Prints the baseline's AP and the paired differences with their intervals; returns them, and
// what was left out, for the JSON output.
nlohmann::ordered_json CompareWithBaseline(const std::string& file, const PairedFrames& p,
                                           const pipeline::EvalOptions& options) {
  const pipeline::EvalResult base = pipeline::Evaluate(p.baseline, options);
  std::printf("baseline %s: AP@0.5 %s, AP@0.7 %s\n", file.c_str(),
              pipeline::FormatAp(base.Ap(0.5)).c_str(), pipeline::FormatAp(base.Ap(0.7)).c_str());
  const std::vector<pipeline::ApInterval> differences =
      pipeline::BootstrapAps(p.frames, options, &p.baseline);
  std::printf("%s", pipeline::BootstrapTable(options.iou_thresholds, differences, true).c_str());
  nlohmann::ordered_json json = {{"file", file},
                                 {"frames_both_have", p.frames.size()},
                                 {"missing_from_baseline", p.missing_from_baseline},
                                 {"missing_from_detections", p.missing_from_detections},
                                 {"in_neither", p.in_neither}};
  if (!p.note.empty()) json["note"] = p.note;
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  for (std::size_t k = 0; k < differences.size(); ++k) {
    const pipeline::ApInterval& d = differences[k];
    rows.push_back({{"iou", options.iou_thresholds[k]},
                    {"baseline_ap", pipeline::ApJson(base.Ap(options.iou_thresholds[k]))},
                    {"difference", pipeline::ApJson(d.value)},
                    {"low", d.low},
                    {"high", d.high},
                    {"episodes", d.episodes}});
  }
  json["differences"] = rows;
  return json;
}

// The frames to score: the JSON files' or, with --opencood, OpenCOOD's saved results on the
// dataset (`opencood` receives what was read and checked, for PREFIX.json).
std::vector<pipeline::EvalFrame> ReadFrames(const EvalFlags& flags, std::set<std::string>* listed,
                                            nlohmann::ordered_json* opencood) {
  const bool json = !flags.detections.empty() || !flags.ground_truth.empty();
  const bool npy = !flags.opencood.empty() || !flags.dataset.empty();
  if (json == npy || (json && (flags.detections.empty() || flags.ground_truth.empty())) ||
      (npy && (flags.opencood.empty() || flags.dataset.empty()))) {
    throw Error(
        "expected --detections FILE --gt FILE, or --opencood NPY_DIR --dataset SPLIT_DIR "
        "(OpenCOOD's saved results on a dataset split)");
  }
  if (json) return pipeline::ReadEvalFiles(flags.detections, flags.ground_truth, listed);
  if (!flags.baseline.empty()) {
    throw Error("--baseline: compares JSON detections on the same --gt; not with --opencood");
  }
  pipeline::OpenCoodOptions options;
  // Each file lists its boxes by descending score: enough to rank them within a sample.
  options.allow_unscored = flags.sorting == "local";
  const pipeline::OpenCoodResults results =
      pipeline::ReadOpenCoodResults(flags.opencood, flags.dataset, options);
  std::printf("%s", results.Summary(flags.opencood, flags.dataset).c_str());
  *opencood = results.Json(flags.opencood, flags.dataset);
  for (const pipeline::EvalFrame& f : results.frames) listed->insert(f.id);
  return results.frames;
}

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
  std::set<std::string> listed;
  nlohmann::ordered_json opencood;
  const std::vector<pipeline::EvalFrame> frames = ReadFrames(flags, &listed, &opencood);
  std::optional<PairedFrames> paired;  // before any output: with nothing to pair, none
  if (!flags.baseline.empty()) paired = PairWithBaseline(flags, frames, listed);
  const pipeline::EvalResult result = pipeline::Evaluate(frames, options);
  std::printf("%s", result.Table().c_str());
  std::printf("%s", pipeline::BoxQualityTable(pipeline::MeasureBoxErrors(frames, 0.5, options),
                                              pipeline::RecallByClass(frames, 0.5, 0.3, options))
                        .c_str());
  const std::vector<double>& ious = options.iou_thresholds;
  std::printf(
      "%s", pipeline::BootstrapTable(ious, pipeline::BootstrapAps(frames, options), false).c_str());
  nlohmann::ordered_json baseline;
  if (paired) baseline = CompareWithBaseline(flags.baseline, *paired, options);
  if (!flags.out.empty()) {
    std::string json = result.Json();
    if (!baseline.is_null() || !opencood.is_null()) {
      nlohmann::ordered_json with = nlohmann::ordered_json::parse(json);
      if (!baseline.is_null()) with["baseline"] = baseline;
      if (!opencood.is_null()) with["opencood"] = opencood;
      json = with.dump(1) + "\n";
    }
    WriteFileAtomically(flags.out + ".json", json);
    WriteFileAtomically(flags.out + ".csv", result.Csv());
    std::printf("wrote %s.json and %s.csv\n", flags.out.c_str(), flags.out.c_str());
  }
}

}  // namespace

void AddEvalCommand(CLI::App* app) {
  auto flags = std::make_shared<EvalFlags>();
  CLI::App* cmd = app->add_subcommand("eval", "Score saved detections against ground truth (AP)");
  cmd->add_option("--detections", flags->detections, "detections JSON (with --gt)");
  cmd->add_option("--gt", flags->ground_truth, "ground-truth JSON (with --detections)");
  cmd->add_option("--opencood", flags->opencood,
                  "OpenCOOD's saved results (inference.py --save_npy: %04d_pred.npy, _gt.npy, "
                  "optional _score.npy; with --dataset)");
  cmd->add_option("--dataset", flags->dataset,
                  "the dataset split OpenCOOD ran on (its validate_dir, e.g. DIR/test)");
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
