// codiff calib-bench [--scenario FILE ...] [--frames N] [--sigmas 0.2,0.4,...] [--weights FILE]
//                    [--boxes gt|detector|both] [--delay MS [--calibrate-at capture|arrival]]
//                    [--out PREFIX]
// The calibration report: per scenario, noise level and aligner (none, pcm, coalign, roco), the
// relative-pose errors before and after (median, 95th percentile), match precision and recall
// against the true identities, fallback rate and ms per ego-frame; on ground-truth boxes jittered
// like a detector and on the detector's boxes. With --delay the senders' boxes and poses are of
// tick t - MS // 100 and the truth is the ego at t against the sender at t - k.
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/cooperative/calibration_study.h"
#include "pipeline/frame_source.h"
#include "sim/base/config_io.h"
#include "sim/base/files.h"
#include "sim/base/progress.h"
#include "tools/commands.h"
#include "tools/flags.h"

namespace codiff::tools {

namespace {

struct CalibBenchFlags {
  std::vector<std::string> scenarios{"scenarios/intersection.yaml", "scenarios/urban_grid.yaml",
                                     "scenarios/highway.yaml", "scenarios/dense_jam.yaml"};
  int frames = 100;
  int scan_every = 2;
  std::vector<double> sigmas{0.2, 0.4, 0.6, 0.8, 1.0};
  std::string boxes = "both";
  std::string weights;  ///< empty: the shipped weights (ShippedWeights())
  double tau2 = -1;
  double tau1 = -1;
  int min_matches = -1;
  std::string edge_similarity;
  int threads = 2;
  double delay_ms = 0;
  pipeline::calib::CalibrateAt calibrate_at = pipeline::calib::CalibrateAt::kCapture;
  std::string out;
};

void RunCalibBench(const CalibBenchFlags& flags) {
  pipeline::SetDetectorThreads(flags.threads);
  std::unique_ptr<pipeline::Detector> detector;
  if (flags.boxes != "gt") {
    detector = std::make_unique<pipeline::Detector>(
        pipeline::Detector::Load(WeightsOrShipped(flags.weights)));
  }
  pipeline::CalibrationStudyConfig config;
  config.sigmas = flags.sigmas;
  if (flags.tau2 > 0) config.calibration.tau2 = flags.tau2;
  if (flags.tau1 >= 0) config.calibration.tau1 = flags.tau1;
  if (flags.min_matches > 0) config.calibration.min_matches = flags.min_matches;
  if (!flags.edge_similarity.empty()) config.calibration.edge_similarity = flags.edge_similarity;
  config.calibration.Validate("calib-bench flags");
  // Frames of 100 ms, as the channel counts them (ms // 100).
  config.delay_frames = static_cast<int>(std::floor(flags.delay_ms / 100.0 + 1e-9));
  config.calibrate_at = flags.calibrate_at;
  pipeline::CalibrationStudy study(config, detector.get());
  std::string note = "per-frame Gaussian pose noise (ego included), ";
  note += config.delay_frames == 0
              ? std::string("no delay; ")
              : "senders delayed " + std::to_string(config.delay_frames) + " frames (" +
                    std::to_string(100 * config.delay_frames) + " ms), calibrated at " +
                    config::NameOf(config.calibrate_at) + "; ";
  for (const std::string& file : flags.scenarios) {
    sim::Scenario scenario = sim::LoadScenario(file);
    if (detector) pipeline::RequireKnownClasses(detector->config(), scenario, flags.weights);
    scenario.frames = flags.frames;
    sim::Validate(scenario);
    if (config.delay_frames >= flags.frames) {
      throw MakeError("--delay: expected less than the run's ", flags.frames,
                      " frames x 100 ms, got ", flags.delay_ms, " ms");
    }
    pipeline::SimulatedFrames source(scenario, -1, flags.scan_every, config.delay_frames);
    note += source.Describe() + "; ";
    ProgressBar progress("calib " + scenario.name, source.size());
    std::int64_t done = 0;
    while (std::optional<pipeline::CooperativeFrame> frame = source.Next()) {
      study.Process(scenario.name, *frame);
      if (!frame->history_only) progress.Update(++done);
    }
    progress.Finish();
  }
  const std::vector<pipeline::CalibrationRow> rows = study.Rows();
  std::printf("%s\n%s", note.c_str(), pipeline::CalibrationStudy::Table(rows).c_str());
  std::printf(
      "(pairs: ego-sender pairs; worse: fraction whose translation error grew; prec/recal: "
      "matches against true identities; covis: objects both sent; ms per ego-frame)\n");
  if (!flags.out.empty()) {
    WriteFileAtomically(flags.out + ".json", pipeline::CalibrationStudy::Json(rows, note));
    std::printf("wrote %s.json\n", flags.out.c_str());
  }
}

}  // namespace

void AddCalibBenchCommand(CLI::App* app) {
  auto flags = std::make_shared<CalibBenchFlags>();
  CLI::App* cmd =
      app->add_subcommand("calib-bench", "Pose-calibration report: PCM vs CoAlign- vs RoCo-style");
  cmd->add_option("--scenario", flags->scenarios, "scenario YAML(s) (default: all four)");
  cmd->add_option("--frames", flags->frames, "ticks per scenario")->check(IntAtLeast(1));
  cmd->add_option("--scan-every", flags->scan_every, "study every N-th tick")->check(IntAtLeast(1));
  cmd->add_option("--sigmas", flags->sigmas, "noise levels sigma_t m = sigma_r deg")
      ->delimiter(',')
      ->check(NonNegativeReal());
  cmd->add_option("--boxes", flags->boxes, "gt | detector | both")
      ->check(OneOf({"gt", "detector", "both"}));
  cmd->add_option("--weights", flags->weights, "detector weights (for --boxes detector|both)");
  cmd->add_option("--tau2", flags->tau2, "PCM candidate distance (m)")->check(PositiveReal());
  cmd->add_option("--min-matches", flags->min_matches,
                  "PCM's and RoCo's fewest matched objects to calibrate a sender (default 3; the "
                  "fb>=3 column still counts senders sharing 3)")
      ->check(IntAtLeast(1));
  cmd->add_option("--tau1", flags->tau1, "PCM minimum similarity of a kept match")
      ->check(NonNegativeReal());
  cmd->add_option("--edge-similarity", flags->edge_similarity,
                  "PCM edge term: vector (heading-robust, default) | pose (the paper's Eq. 4)")
      ->check(OneOf(pipeline::calib::EdgeSimilarityNames()));
  cmd->add_option("--threads", flags->threads, "libtorch threads")->check(IntAtLeast(1));
  cmd->add_option("--delay", flags->delay_ms,
                  "the senders' messages are this old (ms; frames of 100 ms)")
      ->check(NonNegativeReal());
  cmd->add_option("--calibrate-at", flags->calibrate_at,
                  "with --delay: capture (against the ego's boxes of the senders' tick, carried "
                  "by its odometry) or arrival (against the ego's boxes of now)")
      ->transform(Named<pipeline::calib::CalibrateAt>());
  cmd->add_option("--out", flags->out, "write PREFIX.json");
  cmd->callback([flags] { RunCalibBench(*flags); });
}

}  // namespace codiff::tools
