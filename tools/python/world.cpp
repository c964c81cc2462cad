// codiff.World: a scenario's traffic (SUMO, through libsumo) and LiDAR (Embree) stepped from
// Python, tick by tick, in memory. Each step gives a Tick: the ground truth of every actor and,
// per agent, its true pose and its sweep. The sweep is stored field by field (x, y, z,
// intensity, ring, time, label), and each field reaches Python as a read-only numpy view of the
// tick's own memory: nothing is copied, and a view keeps its tick's data alive.
#include "tools/python/world.h"

#include <pybind11/stl.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/frame_source.h"
#include "pipeline/frames.h"
#include "sim/base/error.h"
#include "sim/scenario.h"

namespace codiff::python {

namespace {

using Frame = pipeline::CooperativeFrame;

// The scenario file with `overrides` (a dict of scenario settings) read over it.
sim::Scenario ScenarioOf(const std::string& path, const py::dict& overrides) {
  const sim::Scenario scenario = sim::LoadScenario(path);
  if (overrides.empty()) return scenario;
  return sim::OverlayScenario(scenario, YamlOf(overrides), "World overrides");
}

// A read-only view of `values` that keeps `owner` (the Agent holding the frame) alive.
template <class T>
py::array View(const std::vector<T>& values, const py::handle& owner) {
  if (values.empty()) return py::array_t<T>(0);
  py::array view(py::dtype::of<T>(), {static_cast<py::ssize_t>(values.size())},
                 {static_cast<py::ssize_t>(sizeof(T))}, values.data(), owner);
  // Several arrays and the C++ side share the tick: none of them may change it.
  py::detail::array_proxy(view.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return view;
}

py::dict ActorsOf(const Frame& frame) {
  const auto n = static_cast<py::ssize_t>(frame.actors.size());
  py::array_t<double> boxes({n, py::ssize_t{7}}), velocities({n, py::ssize_t{3}});
  py::array_t<std::int32_t> uids(n);
  py::list ids, classes;
  auto b = boxes.mutable_unchecked<2>();
  auto v = velocities.mutable_unchecked<2>();
  auto u = uids.mutable_unchecked<1>();
  for (py::ssize_t i = 0; i < n; ++i) {
    const sim::Actor& a = frame.actors[static_cast<std::size_t>(i)];
    const double row[7] = {a.center.x(), a.center.y(), a.center.z(), a.size.x(),
                           a.size.y(),   a.size.z(),   a.yaw};
    for (int k = 0; k < 7; ++k) b(i, k) = row[k];
    for (int k = 0; k < 3; ++k) v(i, k) = a.velocity[k];
    u(i) = a.uid;
    ids.append(a.id);
    classes.append(sim::ActorClassName(a.cls));
  }
  py::dict actors;
  actors["ids"] = ids;
  actors["uids"] = uids;
  actors["classes"] = classes;
  actors["boxes"] = boxes;
  actors["velocities"] = velocities;
  return actors;
}

const char* KindName(sim::AgentKind kind) {
  return kind == sim::AgentKind::kRsu ? "rsu" : "vehicle";
}

void BindAgent(py::module_& m) {
  py::class_<Agent> agent(m, "Agent",
                          "One agent at one tick: its true pose and its LiDAR sweep, in its "
                          "sensor frame L (x forward, y left, z up, m).");
  agent.def_property_readonly("id", [](const Agent& a) { return a.get().id; })
      .def_property_readonly("kind", [](const Agent& a) { return KindName(a.get().kind); })
      .def_property_readonly(
          "pose", [](const Agent& a) { return PoseArray(a.get().lidar); },
          "true LiDAR pose in the world: [x, y, z, yaw] (for scoring; a receiver never has it)")
      .def_property_readonly(
          "actor_uid", [](const Agent& a) { return a.get().actor_uid; },
          "uid of the vehicle carrying it (tick.actors['uids']; -1 for a roadside unit)")
      .def_property_readonly(
          "vehicle_pose", [](const Agent& a) { return PoseArray(a.get().vehicle); },
          "true pose of the carrying vehicle's box on the ground: [x, y, z, yaw]")
      .def_property_readonly("speed", [](const Agent& a) { return a.get().speed; })
      .def_property_readonly("sensor", [](const Agent& a) { return a.get().cloud.sensor; })
      .def("__len__", [](const Agent& a) { return a.get().cloud.size(); })
      .def(
          "xyzi", [](const Agent& a) { return XyziArray(&a.get().cloud); },
          "the points as one (N x 4) float32 array of x, y, z, intensity (a copy)")
      .def("__repr__", [](const Agent& a) {
        return "<codiff.Agent " + std::to_string(a.get().id) + " " + KindName(a.get().kind) + ", " +
               std::to_string(a.get().cloud.size()) + " points>";
      });
  // One read-only view per field, over the tick's own memory.
  const auto field = [&agent](const char* name, auto member, const char* doc) {
    agent.def_property_readonly(
        name,
        [member](const py::object& self) {
          return View(self.cast<const Agent&>().get().cloud.*member, self);
        },
        doc);
  };
  using lidar::PointCloud;
  field("x", &PointCloud::x, "float32 view, m");
  field("y", &PointCloud::y, "float32 view, m");
  field("z", &PointCloud::z, "float32 view, m");
  field("intensity", &PointCloud::intensity, "float32 view, [0, 1]");
  field("ring", &PointCloud::ring, "uint16 view: the beam, 0 = lowest");
  field("time", &PointCloud::time, "float32 view: s since the sweep started");
  field("label", &PointCloud::label,
        "int32 view: the actor uid hit (>= 0) or a surface class (< 0)");
}

}  // namespace

World::World(const std::string& scenario, std::optional<std::int64_t> seed,
             const py::dict& overrides)
    : path_(scenario), seed_(seed), scenario_(ScenarioOf(scenario, overrides)) {
  if (seed && *seed < 0) throw MakeError("World: seed: expected >= 0, got ", *seed);
  const py::gil_scoped_release release;  // SUMO's start takes a while
  source_ = std::make_unique<pipeline::SimulatedFrames>(scenario_, seed.value_or(-1));
  description_ = source_->Describe();
}

std::optional<Tick> World::Step() {
  if (!source_) return std::nullopt;
  std::optional<Frame> frame;
  {
    const py::gil_scoped_release release;  // traffic and ray casting run without the GIL
    frame = source_->Next();
  }
  if (!frame) {
    source_.reset();
    return std::nullopt;
  }
  return Tick{std::make_shared<const Frame>(std::move(*frame))};
}

void BindWorld(py::module_& m) {
  BindAgent(m);
  py::class_<Tick>(m, "Tick", "One simulated tick: the ground truth and every agent's sweep.")
      .def_property_readonly(
          "t", [](const Tick& t) { return t.frame->time; }, "simulation time, s")
      .def_property_readonly(
          "tick", [](const Tick& t) { return t.frame->tick; },
          "tick index, 0 at the end of the warm-up")
      .def_property_readonly(
          "actors", [](const Tick& t) { return ActorsOf(*t.frame); },
          "every actor: ids, uids, classes, boxes (N x 7: x, y, z, l, w, h, yaw in the world), "
          "velocities (N x 3, m/s)")
      .def_property_readonly("agents",
                             [](const Tick& t) {
                               std::vector<Agent> agents;
                               for (std::size_t i = 0; i < t.frame->agents.size(); ++i) {
                                 agents.push_back({t.frame, i});
                               }
                               return agents;
                             })
      .def("__repr__", [](const Tick& t) {
        return "<codiff.Tick " + std::to_string(t.frame->tick) + ", " +
               std::to_string(t.frame->agents.size()) + " agents, " +
               std::to_string(t.frame->actors.size()) + " actors>";
      });

  py::class_<World>(m, "World",
                    "A scenario's traffic and LiDAR, stepped tick by tick.\n\n"
                    "  world = codiff.World('scenarios/intersection.yaml', seed=3,\n"
                    "                       overrides={'frames': 20})\n"
                    "  while (tick := world.step()) is not None: ...\n\n"
                    "overrides: scenario settings read over the file's (unknown keys are "
                    "errors). One World runs at a time per process (libsumo): close() one "
                    "before starting another, or use `with`.")
      .def(py::init<const std::string&, std::optional<std::int64_t>, const py::dict&>(),
           py::arg("scenario"), py::arg("seed") = py::none(), py::arg("overrides") = py::dict())
      .def("step", &World::Step, "the next Tick, or None after the scenario's last tick")
      .def("close", &World::Close, "ends the simulation (SUMO closes)")
      .def_property_readonly("closed", &World::closed)
      .def_property_readonly(
          "frames", [](const World& w) { return w.scenario().frames; },
          "ticks the scenario records")
      .def_property_readonly(
          "step_length", [](const World& w) { return w.scenario().sumo.step; }, "s per tick")
      .def_property_readonly("name", [](const World& w) { return w.scenario().name; })
      .def("__repr__", [](const World& w) { return "<codiff.World " + w.description() + ">"; })
      .def("__enter__", [](World& w) -> World& { return w; })
      .def("__exit__", [](World& w, const py::args&) { w.Close(); })
      .def("__iter__", [](World& w) -> World& { return w; })
      .def("__next__", [](World& w) {
        std::optional<Tick> tick = w.Step();
        if (!tick) throw py::stop_iteration();
        return *tick;
      });
}

}  // namespace codiff::python
