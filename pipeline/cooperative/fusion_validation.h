#pragma once
// Scoring a feature-fusion method as it trains: held-out episodes run through the cooperative
// pipeline as `codiff run` runs them, so the validation curve is the number a user later reads.
//
//   std::vector<ValidationEpisode> episodes = ...;   // e.g. EpisodeFrames of a frame cache
//   ValidationScore v = ValidateFusion(single, "attfuse", trained, std::move(episodes));

#include <memory>
#include <string>
#include <vector>

#include "pipeline/detector/detector.h"
#include "pipeline/detector/validation.h"
#include "pipeline/frame_source.h"

namespace codiff::pipeline {

struct ValidationEpisode {
  std::string name;  ///< how the report names the episode (for its bootstrap), unique
  std::unique_ptr<FrameSource> frames;
};

/// `method` with the weights of `trained` (DetectorConfig::trained_for that method), every
/// other agent's own boxes from `single`, over each episode in turn: the agent of id 0 the ego,
/// the true poses (σ 0), no delay, loss or range limit, no defence, no aligner; AP at IoU 0.5
/// and 0.7 pooled over the episodes (codiff run's ground truth: the vehicles some agent's sweep
/// hit, inside the ego's grid). History-only frames are kept as history, not scored.
/// @throws codiff::Error if `method` is not a feature method `trained` was trained for.
ValidationScore ValidateFusion(const Detector& single, const std::string& method,
                               const Detector& trained, std::vector<ValidationEpisode> episodes);

}  // namespace codiff::pipeline
