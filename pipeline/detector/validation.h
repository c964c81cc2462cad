#pragma once
// Scoring a detector as it trains: each agent's own sweep of held-out frames, detected and
// scored by the project's evaluator as `codiff detect` scores the ego (ego-only protocol).
//
//   ValidationScore v = ValidateDetector(detector, &frames);   // frames: any FrameSource
//   log << step << ',' << v.ap50 << ',' << v.ap70;

#include <chrono>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/detector/detector.h"
#include "pipeline/evaluator.h"
#include "pipeline/frame_source.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

/// Agent `agent`'s detections and the truth inside its grid that it has points on, as one frame
/// of the evaluator: boxes with >= min_points of its points count, those with fewer are
/// don't-care (EvalOptions::invisible "ignore"), unseen ones are left out.
EvalFrame SingleAgentEvalFrame(const CooperativeFrame& frame, std::size_t agent,
                               const std::vector<Detection>& detections,
                               const sim::EvaluationConfig& truth, int min_points, std::string id);

/// The evaluator's settings of that protocol for a detector of `grid`.
EvalOptions SingleAgentEvalOptions(const GridConfig& grid);

struct ValidationScore {
  std::optional<double> ap50, ap70;  ///< empty when no box counted
  std::int64_t frames = 0;           ///< agent-frames scored
  std::int64_t boxes = 0;            ///< counted ground-truth boxes
  double seconds = 0.0;
};

/// The score of evaluated `frames` under `options`, its time counted from `start`: AP at IoU 0.5
/// and 0.7, the frames and their counted (visible) ground-truth boxes.
ValidationScore ScoreFrames(const std::vector<EvalFrame>& frames, const EvalOptions& options,
                            std::chrono::steady_clock::time_point start);

/// Every agent's sweep of every frame `source` yields for evaluation (history-only frames are
/// skipped), detected with `detector` as it is now.
ValidationScore ValidateDetector(const Detector& detector, FrameSource* source, int min_points = 5);

}  // namespace codiff::pipeline
