#include "pipeline/messages.h"

#include "sim/base/error.h"

namespace codiff::pipeline {

void FrameHistory::Push(CooperativeFrame frame) {
  frames_.push_back(std::move(frame));
  while (frames_.size() > capacity_) frames_.pop_front();
}

const CooperativeFrame* FrameHistory::At(std::int64_t tick) const {
  for (const CooperativeFrame& frame : frames_) {
    if (frame.tick == tick) return &frame;
  }
  return nullptr;
}

std::vector<Message> Receive(const FrameHistory& history, int ego_id, const sim::Channel& channel,
                             const MessageSizes& sizes) {
  if (history.empty()) throw Error("Receive: no frames yet");
  const CooperativeFrame& now = history.Latest();
  const AgentFrame* ego = now.FindAgent(ego_id);
  if (ego == nullptr) throw MakeError("Receive: no agent ", ego_id, " at tick ", now.tick);
  std::vector<Message> messages;
  auto send = [&](const AgentFrame& sender) {
    Message m;
    m.sender = sender.id;
    const double distance = (sender.lidar.position - ego->lidar.position).head<2>().norm();
    m.transmission = channel.Send(
        sender.id, ego_id, now.tick, distance,
        [&](std::int64_t tick) {
          const CooperativeFrame* then = history.At(tick);
          const AgentFrame* data = then == nullptr ? nullptr : then->FindAgent(sender.id);
          m.data = data;
          return data == nullptr ? nullptr : &data->lidar;
        },
        sizes && sender.id != ego_id ? sizes(sender.id) : sim::MessageSize{});
    if (!m.transmission.delivered) m.data = nullptr;
    messages.push_back(m);
  };
  send(*ego);
  for (const AgentFrame& agent : now.agents) {
    if (agent.id != ego_id) send(agent);
  }
  return messages;
}

void CheckDelayFits(const sim::Channel& channel, std::int64_t frames, const std::string& source) {
  const int delay = channel.MaxDelayFrames();
  if (delay >= frames) {
    throw MakeError(source, ": 'channel.delay': up to ", delay, " frames of delay (",
                    channel.config().delay, ") does not fit in a recording of ", frames, " frames");
  }
}

}  // namespace codiff::pipeline
