// CooperativeRunner's held ticks (runner.h, HoldTicks): one tick as the ego received it, fused
// on request by the same stages Process runs for codiff run (Calibrate, Place, FuseBoxes).
#include <algorithm>
#include <string>
#include <vector>

#include "pipeline/cooperative/fusion.h"
#include "pipeline/cooperative/runner.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"

namespace codiff::pipeline {

void CooperativeRunner::HoldTicks() {
  if (link_groups_.size() > 1) {
    std::string groups;
    for (const LinkGroup& g : link_groups_) groups += (groups.empty() ? "" : ", ") + g.name;
    throw MakeError("cooperative run: with a link model the methods receive different messages (",
                    groups, "); hold ticks for methods whose messages weigh the same");
  }
  hold_ = true;
}

CooperativeRunner::HeldReception CooperativeRunner::Held(int noise_index) const {
  const auto it = held_.find(noise_index);
  if (!hold_ || it == held_.end()) {
    throw MakeError(
        "cooperative run: no tick is held at noise level ", noise_index,
        hold_ ? " (none processed yet, or no such level)" : " (HoldTicks was not called)");
  }
  const Level& level = it->second;
  HeldReception out;
  out.frame = FrameId();
  out.tick = history_.Latest().tick;
  out.ego_pose = level.ego_pose;
  out.truth = current_->truth;
  for (const Sender& s : level.senders) {
    out.messages.push_back({s.message->sender, s.message->data->kind == sim::AgentKind::kRsu,
                            s.message->transmission.noisy_pose,
                            static_cast<double>(ClaimedAge(*s.message)) * scenario_.sumo.step,
                            s.content.boxes, s.content.cloud});
  }
  for (const Level::Refusal& r : level.refused) out.refused.emplace_back(r.sender, r.reason);
  return out;
}

CooperativeRunner::Level& CooperativeRunner::HeldLevel(calib::AlignerKind aligner,
                                                       int noise_index) {
  Held(noise_index);  // throws when nothing is held
  if (aligners_.count(aligner) == 0) {
    throw MakeError("cooperative run: aligner '", config::NameOf(aligner),
                    "' is not one of the run's");
  }
  Level& level = held_.at(noise_index);
  const auto key = std::make_pair(noise_index, aligner);
  if (const auto it = held_placed_.find(key); it != held_placed_.end()) {
    level.senders = it->second;
  } else if (WantsMessages()) {
    Calibrate(*aligners_.at(aligner), &level);
    Place(aligner, &level);
    held_placed_[key] = level.senders;
  }
  return level;
}

std::vector<FusionInput::Sender> CooperativeRunner::HeldPlacement(
    calib::AlignerKind aligner, int noise_index,
    std::vector<std::pair<int, std::string>>* refused) {
  const Level& level = HeldLevel(aligner, noise_index);
  std::vector<FusionInput::Sender> placed;
  for (const Sender& s : level.senders) {
    if (!s.placed()) {
      if (refused != nullptr && s.placement) {
        refused->emplace_back(s.message->sender, s.placement->reason);
      }
      continue;
    }
    placed.push_back(InputOf(s, aligner));
  }
  return placed;
}

std::vector<Detection> CooperativeRunner::FuseHeld(const std::string& method,
                                                   calib::AlignerKind aligner, int noise_index,
                                                   const std::vector<int>& senders) {
  if (std::find(config_.methods.begin(), config_.methods.end(), method) == config_.methods.end()) {
    std::string methods;
    for (const std::string& m : config_.methods) methods += (methods.empty() ? "" : " | ") + m;
    throw MakeError("cooperative run: method '", method, "' is not one of the run's (", methods,
                    ")");
  }
  const MethodInfo& info = *FindCooperativeMethod(method);
  const Level& held = HeldLevel(aligner, noise_index);
  const Tick& tick = *held.tick;
  std::vector<Detection> boxes = *tick.ego_boxes;
  if (Receives(method)) {
    // A view of the held level with the chosen senders: they still point into its messages.
    Level view;
    view.noise_index = held.noise_index;
    view.noise = held.noise;
    view.pose_noise = held.pose_noise;
    view.tick = held.tick;
    view.group = held.group;
    view.ego_pose = held.ego_pose;
    view.ego_then = held.ego_then;
    for (const int id : senders) {
      const auto s = std::find_if(held.senders.begin(), held.senders.end(),
                                  [id](const Sender& x) { return x.message->sender == id; });
      if (s == held.senders.end()) {
        throw MakeError("cooperative run: agent ", id, " sent no message the ego let in at frame ",
                        FrameId());
      }
      view.senders.push_back(*s);
    }
    CellCost cost;
    boxes = FuseBoxes(info, aligner, view, &cost);
  }
  return tick.own_vehicle ? DropOwnVehicle(std::move(boxes), *tick.own_vehicle) : boxes;
}

}  // namespace codiff::pipeline
