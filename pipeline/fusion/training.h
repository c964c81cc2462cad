#pragma once
// Training a feature-fusion method (`codiff train fusion`): the detector's trainer
// (pipeline/detector/trainer.h) with each sample's map fused with its senders' before the heads,
// exactly as IntermediateFusion fuses at run time. The senders' encoders run without gradients
// and in eval mode, as at run time (the CPU's budget); the ego's encoder and the heads learn, in
// training mode as the detector did (batch statistics; frozen ones let a fine-tune at 1e-3 drift
// until its heatmap loss grew five-fold within 900 steps).
//
//   DetectorTrainer trainer(&detector, train, MakeTrainingFusion(detector, "fcooper"));
//   trainer.Step(batch_of_cooperative_samples);   // DetectorSample::senders filled

#include <memory>
#include <string>

#include "pipeline/detector/detector.h"
#include "pipeline/detector/trainer.h"

namespace codiff::pipeline::fusion {

/// `detector` (the one being trained) must outlive the result. @throws codiff::Error for a
/// method IntermediateMethods() does not hold.
std::shared_ptr<const net::BatchFusion> MakeTrainingFusion(const Detector& detector,
                                                           const std::string& method);

}  // namespace codiff::pipeline::fusion
