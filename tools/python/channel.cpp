// codiff.Channel, codiff.fuse and codiff.Detector: what the ego receives at each tick of a World
// the user steps, and any built-in method fused on it. The messages come from the runner
// `codiff run` uses (pipeline::LoadedRun over the World's ticks, CooperativeRunner::HoldTicks),
// so the same scenario, seed and settings give the same messages and the same boxes.
//
//   world = codiff.World("scenarios/intersection.yaml", seed=3)
//   channel = codiff.Channel(world, methods=["late", "attfuse"], noise=[0.4], delay_ms=100)
//   for tick in world:
//       messages = channel.receive(tick)      # sender, kind, pose (received), age, boxes, points
//       boxes = codiff.fuse("attfuse", tick, messages, aligner="pcm")
#include <pybind11/stl.h>

#include <algorithm>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/cooperative/runner.h"
#include "pipeline/detector/detector.h"
#include "pipeline/run/run_episodes.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "tools/python/bindings.h"
#include "tools/python/world.h"
#include "tools/shipped.h"

namespace codiff::python {

namespace {

using pipeline::CooperativeRunner;

// A Channel's loaded run and the tick it holds.
struct ChannelState {
  std::unique_ptr<pipeline::LoadedRun> run;
  std::vector<std::string> aligners;  ///< the run's, by name
  std::optional<std::int64_t> last_tick;
  std::int64_t serial = 0;  ///< ticks received so far: which Messages are the held tick's
};

// One tick's messages, as Channel.receive returned them (or a subset of them).
struct Messages {
  std::shared_ptr<ChannelState> channel;
  std::int64_t serial = 0;
  SharedFrame frame;
  std::shared_ptr<const CooperativeRunner::HeldReception> reception;
  std::shared_ptr<const std::vector<py::array_t<float>>> points;  ///< per message of reception
  std::vector<std::size_t> chosen;                                ///< into reception->messages
};

struct Message {
  Messages of;  ///< chosen: this message alone
  const CooperativeRunner::HeldMessage& get() const {
    return of.reception->messages[of.chosen.front()];
  }
};

// The run spec of a Channel: the run's settings from a dict or YAML file and keyword settings;
// the World decides the scenario, the seed and the ticks.
pipeline::RunSpec SpecOf(const World& world, const py::object& spec, const py::kwargs& settings) {
  pipeline::RunSpec out;
  out.cooperative.noise_levels = {0.0};
  const std::string source = py::isinstance<py::str>(spec) ? spec.cast<std::string>() : "Channel";
  if (py::isinstance<py::str>(spec)) {
    config::OverlayConfigText(ReadFileOrThrow(source), source, &out);
  } else if (!spec.is_none()) {
    config::OverlayConfigText(YamlOf(spec), "Channel spec", &out);
  }
  if (settings.size() > 0) config::OverlayConfigText(YamlOf(settings), "Channel settings", &out);
  for (const auto& [set, key] : {std::pair{!out.scenario.empty(), "scenario"},
                                 {!out.seeds.empty(), "seeds"},
                                 {out.frames.has_value(), "frames"},
                                 {out.scan_every != 1, "scan_every"}}) {
    if (set) throw MakeError("Channel: ", key, ": the World decides it, not the channel");
  }
  if (out.cooperative.noise_levels.size() != 1) {
    throw MakeError("Channel: noise: one level per Channel, got ",
                    out.cooperative.noise_levels.size(), " (make a Channel per level)");
  }
  out.scenario = world.path();
  return out;
}

std::shared_ptr<ChannelState> MakeChannel(const World& world, const py::object& spec,
                                          const py::kwargs& settings) {
  const pipeline::RunSpec run_spec = SpecOf(world, spec, settings);
  auto state = std::make_shared<ChannelState>();
  pipeline::RunOptions options;
  options.find_shipped = tools::ShippedWeightsForRun;
  options.where = pipeline::SpecSource::Yaml("Channel");
  {
    const py::gil_scoped_release release;  // loading weights takes a while
    state->run = std::make_unique<pipeline::LoadedRun>(run_spec, options, &world.scenario());
  }
  state->run->runner().HoldTicks();
  if (world.seed()) state->run->runner().BeginEpisode(std::to_string(*world.seed()));
  for (const pipeline::calib::AlignerKind a : run_spec.cooperative.aligners) {
    state->aligners.push_back(config::NameOf(a));
  }
  return state;
}

Messages Receive(const std::shared_ptr<ChannelState>& channel, const Tick& tick) {
  const std::int64_t t = tick.frame->tick;
  if (channel->last_tick && t != *channel->last_tick + 1) {
    throw MakeError("Channel.receive: tick ", t, " after tick ", *channel->last_tick,
                    ": give it every tick of the World, in order (a delayed message comes from "
                    "the ticks before)");
  }
  CooperativeRunner& runner = channel->run->runner();
  {
    const py::gil_scoped_release release;  // every agent's detector, the channel, the encoders
    runner.Process(*tick.frame);
  }
  channel->last_tick = t;
  Messages out;
  out.channel = channel;
  out.serial = ++channel->serial;
  out.frame = tick.frame;
  auto reception = std::make_shared<CooperativeRunner::HeldReception>(runner.Held(0));
  auto points = std::make_shared<std::vector<py::array_t<float>>>();
  // The points are copied now: the runner's history drops the tick they point into.
  for (const CooperativeRunner::HeldMessage& m : reception->messages) {
    points->push_back(XyziArray(m.cloud));
  }
  for (std::size_t i = 0; i < reception->messages.size(); ++i) out.chosen.push_back(i);
  out.reception = std::move(reception);
  out.points = std::move(points);
  return out;
}

// `messages` as one Messages of the held tick: a Messages, or a non-empty list of Message of one.
Messages ChosenOf(const py::handle& messages) {
  if (py::isinstance<Messages>(messages)) return messages.cast<Messages>();
  if (py::isinstance<Message>(messages)) return messages.cast<Message>().of;
  std::optional<Messages> out;
  for (const py::handle item : messages) {
    if (!py::isinstance<Message>(item)) {
      throw MakeError(
          "fuse: messages: expected the Messages of Channel.receive or a list of its "
          "Message");
    }
    const Messages& one = item.cast<const Message&>().of;
    if (!out) {
      out = one;
      out->chosen.clear();
    } else if (one.reception != out->reception) {
      throw MakeError("fuse: messages: from two receptions; give messages of one tick");
    }
    out->chosen.push_back(one.chosen.front());
  }
  if (!out) {
    throw MakeError("fuse: messages: an empty list names no channel; give messages.only([])");
  }
  return *out;
}

pipeline::calib::AlignerKind AlignerOf(const std::string& name) {
  return config::ParseEnum<pipeline::calib::AlignerKind>(name, "fuse: aligner");
}

py::array_t<double> Fuse(const std::string& method, const Tick& tick, const py::handle& given,
                         const std::string& aligner) {
  const Messages messages = ChosenOf(given);
  if (messages.frame != tick.frame) {
    throw MakeError("fuse: the messages are of tick ", messages.frame->tick, ", not of tick ",
                    tick.frame->tick, " given");
  }
  if (messages.serial != messages.channel->serial) {
    throw MakeError("fuse: the messages are of frame ", messages.reception->frame,
                    "; the channel has received later ticks since and holds its latest only");
  }
  std::vector<int> senders;
  for (const std::size_t i : messages.chosen) {
    senders.push_back(messages.reception->messages[i].sender);
  }
  const pipeline::calib::AlignerKind kind = AlignerOf(aligner);
  std::vector<pipeline::Detection> boxes;
  {
    const py::gil_scoped_release release;  // a Python method takes it back when called
    boxes = messages.channel->run->runner().FuseHeld(method, kind, 0, senders);
  }
  return BoxArray(boxes);
}

// The ground truth codiff run scores the held tick against, as codiff.evaluate takes a frame.
py::dict TruthOf(const Messages& m) {
  const auto& truth = m.reception->truth;
  const auto n = static_cast<py::ssize_t>(truth.size());
  py::array_t<double> boxes({n, py::ssize_t{7}});
  auto b = boxes.mutable_unchecked<2>();
  py::list visible, classes, ego_points;
  for (py::ssize_t i = 0; i < n; ++i) {
    const pipeline::GtBox& g = truth[static_cast<std::size_t>(i)];
    const double row[7] = {g.box.center.x(), g.box.center.y(), g.box.center.z(), g.box.size.x(),
                           g.box.size.y(),   g.box.size.z(),   g.box.yaw};
    for (int k = 0; k < 7; ++k) b(i, k) = row[k];
    visible.append(g.visible);
    classes.append(g.cls);
    ego_points.append(g.ego_points);
  }
  py::dict out;
  out["id"] = m.reception->frame;
  out["ground_truth"] = boxes;
  out["visible"] = visible;
  out["classes"] = classes;
  out["ego_points"] = ego_points;
  return out;
}

py::list PlacedOf(const Messages& m, const std::string& aligner) {
  std::vector<std::pair<int, std::string>> refused;
  std::vector<pipeline::FusionInput::Sender> placed;
  {
    const py::gil_scoped_release release;  // calibration
    placed = m.channel->run->runner().HeldPlacement(AlignerOf(aligner), 0, &refused);
  }
  py::list out;
  for (const auto& s : placed) {
    py::dict d;
    d["sender"] = s.id;
    d["pose"] = PoseArray(s.pose);
    d["pose_confirmed"] = s.pose_confirmed;
    d["boxes"] = BoxArray(*s.boxes);
    d["refused"] = "";
    out.append(d);
  }
  for (const auto& [sender, reason] : refused) {
    py::dict d;
    d["sender"] = sender;
    d["refused"] = reason;
    out.append(d);
  }
  return out;
}

Messages Only(const Messages& m, const std::vector<int>& senders) {
  Messages out = m;
  out.chosen.clear();
  for (const int id : senders) {
    const auto& all = m.reception->messages;
    const auto it =
        std::find_if(all.begin(), all.end(), [id](const auto& x) { return x.sender == id; });
    if (it == all.end()) {
      throw MakeError("Messages.only: agent ", id, " sent no message the ego let in at frame ",
                      m.reception->frame);
    }
    out.chosen.push_back(static_cast<std::size_t>(it - all.begin()));
  }
  return out;
}

Message MessageAt(const Messages& m, py::ssize_t i) {
  const auto n = static_cast<py::ssize_t>(m.chosen.size());
  if (i < 0) i += n;
  if (i < 0 || i >= n) throw py::index_error("Messages: index out of range");
  Message one{m};
  one.of.chosen = {m.chosen[static_cast<std::size_t>(i)]};
  return one;
}

void BindMessages(py::module_& m) {
  py::class_<Message>(m, "Message",
                      "One message the ego received and let in: what a receiver has, never the "
                      "sender's true pose.")
      .def_property_readonly("sender", [](const Message& x) { return x.get().sender; })
      .def_property_readonly(
          "kind", [](const Message& x) { return x.get().infrastructure ? "rsu" : "vehicle"; })
      .def_property_readonly(
          "pose", [](const Message& x) { return PoseArray(x.get().received); },
          "the sender's LiDAR pose as received (noisy): [x, y, z, yaw]")
      .def_property_readonly(
          "age", [](const Message& x) { return x.get().age_s; },
          "s: now minus the time the message says it is from")
      .def_property_readonly(
          "boxes", [](const Message& x) { return BoxArray(x.get().boxes); },
          "its boxes (N x 8, in the sender's frame), as sent")
      .def_property_readonly(
          "points", [](const Message& x) { return (*x.of.points)[x.of.chosen.front()]; },
          "its sweep (N x 4: x y z intensity, in the sender's frame), as sent")
      .def("__repr__", [](const Message& x) {
        return "<codiff.Message from " + std::to_string(x.get().sender) + ", " +
               std::to_string(x.get().boxes.size()) + " boxes>";
      });
  py::class_<Messages>(m, "Messages",
                       "The messages the ego let in at one tick (Channel.receive), a sequence of "
                       "Message; refused: (sender, why) of those refused where they entered.")
      .def("__len__", [](const Messages& x) { return x.chosen.size(); })
      .def("__getitem__", &MessageAt)
      .def_property_readonly("frame", [](const Messages& x) { return x.reception->frame; })
      .def_property_readonly("tick", [](const Messages& x) { return x.reception->tick; })
      .def_property_readonly(
          "ego_pose", [](const Messages& x) { return PoseArray(x.reception->ego_pose); },
          "the ego's believed pose: [x, y, z, yaw]")
      .def_property_readonly("refused", [](const Messages& x) { return x.reception->refused; })
      .def("only", &Only, py::arg("senders"), "these senders' messages (ids), for fuse")
      .def("placed", &PlacedOf, py::arg("aligner") = "none",
           "where the ego places each message with `aligner` (calibrated, then judged by the "
           "defence): dicts of sender, pose, pose_confirmed, boxes kept, or refused (why)")
      .def("__repr__", [](const Messages& x) {
        return "<codiff.Messages " + std::to_string(x.chosen.size()) + " at frame " +
               x.reception->frame + ">";
      });
}

// A single-agent detector on an agent's sweep.
struct Detector {
  std::shared_ptr<const pipeline::Detector> detector;
};

Detector LoadDetector(const std::optional<std::string>& weights) {
  const std::string file = tools::WeightsOrShipped(weights.value_or(""));
  const py::gil_scoped_release release;
  return {std::make_shared<const pipeline::Detector>(pipeline::Detector::Load(file))};
}

}  // namespace

void BindChannel(py::module_& m) {
  BindMessages(m);
  py::class_<ChannelState, std::shared_ptr<ChannelState>>(
      m, "Channel",
      "Channel(world, spec=None, **settings): the messages the ego receives at each tick of "
      "`world`, made as `codiff run` makes them. spec (a dict or a run-spec YAML file) and the "
      "keyword settings are a run's (methods, aligners, noise: one level, delay_ms, attackers, "
      "weights, fusion_weights, defence, ...); the World decides the scenario, seed and ticks.")
      .def(py::init(&MakeChannel), py::arg("world"), py::arg("spec") = py::none())
      .def("receive", &Receive, py::arg("tick"),
           "The Messages the ego lets in at `tick` (give every tick of the World, in order).")
      .def(
          "truth",
          [](const std::shared_ptr<ChannelState>& c, const Messages& messages) {
            if (messages.channel != c)
              throw MakeError("Channel.truth: messages of another channel");
            return TruthOf(messages);
          },
          py::arg("messages"),
          "The ground truth codiff run scores that tick against (for scoring only), as a frame "
          "of codiff.evaluate: id, ground_truth, visible, classes, ego_points.")
      .def_property_readonly(
          "range",
          [](const std::shared_ptr<ChannelState>& c) {
            const pipeline::BevRange r = *c->run->runner().ReportOptions().range;
            return std::vector<double>{r.x_min, r.y_min, r.x_max, r.y_max};
          },
          "where codiff run evaluates: the detector's grid, for codiff.evaluate's range")
      .def_property_readonly("aligners", [](const ChannelState& c) { return c.aligners; });
  m.def("fuse", &Fuse, py::arg("method"), py::arg("tick"), py::arg("messages"),
        py::arg("aligner") = "none",
        "`method`'s boxes (N x 8 in the ego's frame) at `tick` over `messages` (a Messages, a "
        "list of its Message, or messages.only([...])), calibrated with `aligner`: what codiff "
        "run scores, the ego's own body dropped. The method and aligner must be the channel's.");
  py::class_<Detector>(m, "Detector",
                       "Detector(weights=None): the single-agent PointPillars detector (None: "
                       "the shipped weights).")
      .def(py::init(&LoadDetector), py::arg("weights") = py::none())
      .def(
          "detect",
          [](const Detector& d, const Agent& agent) {
            std::vector<pipeline::Detection> boxes;
            {
              const py::gil_scoped_release release;
              boxes = d.detector->DetectInLidarFrame(agent.get().cloud,
                                                     pipeline::SensorHeight(agent.get()));
            }
            return BoxArray(boxes);
          },
          py::arg("agent"),
          "The agent's detections on its own sweep: (N x 8) boxes in its LiDAR frame, as every "
          "agent of codiff run detects before it sends.");
}

}  // namespace codiff::python
