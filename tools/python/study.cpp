// codiff.Study: one experiment (the run spec of `codiff run` and sweeps) run from Python, with
// the user's own methods beside the built-in ones on the same frames, noise draws and delays,
// scored and reported as `codiff run` reports them. And the building blocks a user's method may
// call: to_ego (place boxes received from a sender) and nms (the detector's rotated NMS).
//
//   study = codiff.Study({"scenario": "scenarios/intersection.yaml", "seeds": [3],
//                         "frames": 11, "methods": ["none", "late"]})
//   study.add_method("mine", lambda ego, messages: ego.boxes)
//   result = study.run()
//   print(result.table)
#include <pybind11/stl.h>

#include <algorithm>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/cooperative/fusion.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/detector/nms.h"
#include "pipeline/run/run_episodes.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "tools/python/bindings.h"
#include "tools/shipped.h"

namespace codiff::python {

namespace {

using pipeline::Detection;
using pipeline::FusionInput;

// The Python functions behind the registry's entries of methods added from Python, by name.
// The registry keeps an entry for the process's life; a later add_method of the same name and
// message kind rebinds it here. Read and written with the GIL held.
std::map<std::string, py::function>& PythonMethods() {
  static auto* methods = new std::map<std::string, py::function>;  // never destroyed: outlives
  return *methods;                                                 // the interpreter's exit
}

// "ValueError: bad input": the exception's type and message, on one line.
std::string OneLine(const py::error_already_set& e) {
  std::string text = py::str(e.value()).cast<std::string>();
  const std::size_t newline = text.find('\n');
  if (newline != std::string::npos) text = text.substr(0, newline);
  return py::str(e.type().attr("__name__")).cast<std::string>() + ": " + text;
}

// What the user's function receives: the ego's side and one object per placed sender, copies
// (they may be kept past the call). Never a true pose.
std::pair<py::object, py::list> ArgumentsOf(const FusionInput& in) {
  const py::object space = py::module_::import("types").attr("SimpleNamespace");
  const pipeline::PostprocessConfig& post = *in.postprocess;
  py::object ego =
      space(py::arg("frame") = in.frame, py::arg("pose") = PoseArray(in.ego_pose),
            py::arg("points") = XyziArray(in.ego_cloud), py::arg("boxes") = BoxArray(*in.ego_boxes),
            py::arg("sensor_height") = in.ego_sensor_height, py::arg("nms_iou") = post.nms_iou,
            py::arg("max_detections") = post.max_detections,
            py::arg("score_threshold") = post.score_threshold);
  py::list messages;
  for (const FusionInput::Sender& s : in.senders) {
    messages.append(
        space(py::arg("sender") = s.id, py::arg("kind") = s.infrastructure ? "rsu" : "vehicle",
              py::arg("pose") = PoseArray(s.pose), py::arg("pose_confirmed") = s.pose_confirmed,
              py::arg("age") = s.age_s, py::arg("boxes") = BoxArray(*s.boxes),
              py::arg("points") = s.cloud ? py::object(XyziArray(s.cloud)) : py::none()));
  }
  return {ego, messages};
}

// The registry's fuse function of the Python method `name`: the call under the GIL, its
// result checked; whatever goes wrong is one codiff::Error naming the method and the frame.
std::vector<Detection> CallPython(const std::string& name, const FusionInput& in) {
  const py::gil_scoped_acquire gil;
  const std::string where = "method '" + name + "' at frame " + in.frame;
  try {
    auto [ego, messages] = ArgumentsOf(in);
    const py::object boxes = PythonMethods().at(name)(ego, messages);
    return BoxesOf(boxes, where);
  } catch (py::error_already_set& e) {
    // Ctrl-C and sys.exit() stop the study, as they would stop any Python loop.
    if (e.matches(PyExc_KeyboardInterrupt) || e.matches(PyExc_SystemExit)) throw;
    throw MakeError(where, ": ", OneLine(e));
  }
}

pipeline::MessageKind KindOf(const std::string& message) {
  if (message == "boxes") return pipeline::MessageKind::kBoxes;
  if (message == "points") return pipeline::MessageKind::kPoints;
  throw MakeError("add_method: message: expected boxes | points, got '", message, "'");
}

}  // namespace

void AddPythonMethod(const std::string& name, const py::function& fn, const std::string& message,
                     const std::string& summary) {
  const pipeline::MessageKind kind = KindOf(message);
  if (const pipeline::MethodInfo* known = pipeline::FindCooperativeMethod(name)) {
    if (PythonMethods().count(name) == 0) {
      throw MakeError("add_method: '", name, "' is a built-in method; choose another name");
    }
    if (known->message != kind) {
      throw MakeError("add_method: '", name, "' was added with other messages; choose another ",
                      "name");
    }
    PythonMethods()[name] = fn;
    return;
  }
  pipeline::MethodInfo info;
  info.name = name;
  info.message = kind;
  info.summary = summary.empty() ? "a Python method" : summary;
  info.fuse = [name](const FusionInput& in) { return CallPython(name, in); };
  pipeline::RegisterCooperativeMethod(std::move(info));
  PythonMethods()[name] = fn;
}

namespace {

// A spec from a YAML file's path or a dict, with keyword settings over it.
pipeline::RunSpec SpecOf(const py::object& spec, const py::kwargs& settings, std::string* source) {
  pipeline::RunSpec out;
  if (py::isinstance<py::str>(spec)) {
    *source = spec.cast<std::string>();
    out = config::ReadConfigText<pipeline::RunSpec>(ReadFileOrThrow(*source), *source);
  } else {
    *source = "Study spec";
    out = config::ReadConfigText<pipeline::RunSpec>(YamlOf(spec), *source);
  }
  if (settings.size() > 0) {
    config::OverlayConfigText(YamlOf(settings), "Study keyword settings", &out);
  }
  return out;
}

class Study {
 public:
  explicit Study(const py::object& spec, const py::kwargs& settings)
      : spec_(SpecOf(spec, settings, &source_)) {}

  void AddMethod(const std::string& name, const py::function& fn, const std::string& message,
                 const std::string& summary) {
    AddPythonMethod(name, fn, message, summary);
    std::vector<std::string>& methods = spec_.cooperative.methods;
    if (std::find(methods.begin(), methods.end(), name) == methods.end()) methods.push_back(name);
  }

  py::dict Run(bool progress) {
    pipeline::RunOptions options;
    options.find_shipped = tools::ShippedWeightsForRun;
    options.progress_bars = progress;
    options.where = pipeline::SpecSource::Yaml(source_);
    pipeline::CooperativeReport report;
    {
      const py::gil_scoped_release release;  // the user's methods take it back when called
      const pipeline::RunOutcome outcome = pipeline::RunEpisodes(spec_, options);
      report = pipeline::MakeCooperativeReport(outcome.tally, outcome.options, outcome.description,
                                               outcome.settings);
    }
    py::dict result = py::module_::import("json").attr("loads")(report.Json());
    result["table"] = report.Table();
    return result;
  }

  const pipeline::RunSpec& spec() const { return spec_; }

 private:
  std::string source_;
  pipeline::RunSpec spec_;
};

// A pose given as [x, y, z, yaw]. @throws codiff::Error naming `what` for anything else.
sim::PlanarPose PoseOf(const py::handle& p, const char* what) {
  const auto a = py::array_t<double, py::array::forcecast>::ensure(p);
  if (!a || a.ndim() != 1 || a.size() != 4) throw MakeError(what, ": expected [x, y, z, yaw]");
  sim::PlanarPose out;
  out.position = {a.at(0), a.at(1), a.at(2)};
  out.yaw = a.at(3);
  return out;
}

// Boxes of a sender (N x 8, in its frame Lj) placed in the ego's frame E.
py::array_t<double> ToEgo(const py::handle& boxes, const py::handle& sender_pose,
                          const py::handle& ego_pose) {
  const std::vector<Detection> placed = pipeline::PlaceDetections(
      PoseOf(ego_pose, "to_ego: ego_pose"), PoseOf(sender_pose, "to_ego: sender_pose"),
      BoxesOf(boxes, "to_ego: boxes"));
  return BoxArray(placed);
}

// Points of a sender (N x >= 3, x y z first, in its frame Lj) moved into the ego's frame E; the
// other columns (intensity, ...) are kept.
py::array_t<float> PointsToEgo(const py::handle& points, const py::handle& sender_pose,
                               const py::handle& ego_pose) {
  const auto p = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(points);
  if (!p || p.ndim() != 2 || p.shape(1) < 3) {
    throw MakeError("points_to_ego: points: expected an (N x >= 3) array, x y z first");
  }
  const Eigen::Isometry3f X =
      pipeline::EgoFromSender(PoseOf(ego_pose, "points_to_ego: ego_pose"),
                              PoseOf(sender_pose, "points_to_ego: sender_pose"))
          .cast<float>();
  py::array_t<float> out({p.shape(0), p.shape(1)});
  const auto in = p.unchecked<2>();
  auto o = out.mutable_unchecked<2>();
  for (py::ssize_t i = 0; i < p.shape(0); ++i) {
    const Eigen::Vector3f q = X * Eigen::Vector3f(in(i, 0), in(i, 1), in(i, 2));
    o(i, 0) = q.x(), o(i, 1) = q.y(), o(i, 2) = q.z();
    for (py::ssize_t k = 3; k < p.shape(1); ++k) o(i, k) = in(i, k);
  }
  return out;
}

// The indices the detector's rotated NMS keeps, in score order.
std::vector<int> Nms(const py::handle& boxes, double iou, int max_detections) {
  const std::vector<Detection> all = BoxesOf(boxes, "nms: boxes");
  std::vector<pipeline::Box3d> b;
  std::vector<float> scores;
  for (const Detection& d : all) {
    b.push_back(d.box);
    scores.push_back(static_cast<float>(d.score));
  }
  return pipeline::RotatedNms(b, scores, iou, max_detections);
}

}  // namespace

void BindStudy(py::module_& m) {
  py::class_<Study>(
      m, "Study",
      "One experiment, as `codiff run` runs it: Study(spec, **settings) with spec a run-spec "
      "YAML file or a dict of its fields (scenario, seeds, frames, scan_every, methods, "
      "aligners, noise, delay_ms, attackers, ...), keyword settings over it.")
      .def(py::init<const py::object&, const py::kwargs&>(), py::arg("spec") = py::none())
      .def("add_method", &Study::AddMethod, py::arg("name"), py::arg("fn"),
           py::arg("message") = "boxes", py::arg("summary") = "",
           "Adds fn(ego, messages) -> (N x 8) boxes (x, y, z, l, w, h, yaw, score) in the "
           "ego's LiDAR frame. ego: frame, pose (believed [x, y, z, yaw]), points (N x 4 in "
           "its frame), boxes (its own detections), sensor_height, nms_iou, max_detections, "
           "score_threshold. Each message: sender, kind, pose (as received or calibrated), "
           "pose_confirmed, age (s), boxes (in the sender's frame), points (message='points'). "
           "A method that raises or returns bad boxes fails its own cells, not the study.")
      .def("run", &Study::Run, py::arg("progress") = false,
           "Runs every episode; the report as `codiff run --out` writes it (rows, comparisons, "
           "standings), with 'table': the text table.")
      .def_property_readonly("methods",
                             [](const Study& s) { return s.spec().cooperative.methods; });
  m.def("to_ego", &ToEgo, py::arg("boxes"), py::arg("sender_pose"), py::arg("ego_pose"),
        "A sender's boxes (N x 8 in its frame) placed in the ego's frame, as late fusion does.");
  m.def("points_to_ego", &PointsToEgo, py::arg("points"), py::arg("sender_pose"),
        py::arg("ego_pose"),
        "A sender's points (N x >= 3, x y z first, in its frame) moved into the ego's frame, as "
        "early fusion moves them; the other columns are kept.");
  m.def("nms", &Nms, py::arg("boxes"), py::arg("iou"), py::arg("max_detections") = 100,
        "Indices of the boxes the detector's rotated BEV NMS keeps, best score first.");
}

}  // namespace codiff::python
