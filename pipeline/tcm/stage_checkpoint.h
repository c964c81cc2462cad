#pragma once
// The checkpoints of the TCM's trainers (tcm_trainer.h's stages, latent_trainer.h's denoiser on a
// latent level): the detector's weights and the run's stream (net::SaveArchive), the optimiser's
// state, the step and the stage's name, which a resume must match. Internal to pipeline/tcm.

#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <string>

#include "pipeline/detector/detector.h"
#include "pipeline/detector/trainer.h"

namespace codiff::pipeline::tcm {

/// `more` writes what a trainer keeps beside (e.g. averaged weights).
void SaveStageCheckpoint(const Detector& detector, const std::string& path,
                         const StreamRecord& stream, torch::optim::Adam& adam, std::int64_t step,
                         const std::string& stage,
                         const std::function<void(torch::serialize::OutputArchive*)>& more = {});

/// Loads the weights into `detector` and the optimiser's state into `adam`, and returns the step;
/// `more` reads what SaveStageCheckpoint's wrote. The stage is checked before anything loads.
/// @throws codiff::Error naming `path`: missing, unreadable, of another stage (both named), of
/// another config or recorded another stream.
std::int64_t LoadStageCheckpoint(
    Detector* detector, const std::string& path, const StreamRecord& stream,
    torch::optim::Adam* adam, const std::string& stage,
    const std::function<void(torch::serialize::InputArchive&)>& more = {});

}  // namespace codiff::pipeline::tcm
