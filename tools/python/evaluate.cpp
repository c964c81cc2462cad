// codiff.evaluate: the project's evaluator (pipeline/evaluator.h) on frames a Python user built:
// the same AP as `codiff eval` (BEV rotated IoU, VOC all-point, global or local sorting, buckets
// by distance and by the ego's own points on each box), for detections of any origin.
//
//   result = codiff.evaluate([{"id": "3:10", "detections": dets, "ground_truth": gt}])
//   result["rows"][1]["ap"]   # AP@0.5 over every box
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/evaluator.h"
#include "sim/base/error.h"
#include "tools/python/bindings.h"

namespace codiff::python {

namespace {

// An (N x 7) array of x, y, z, length, width, height, yaw. @throws codiff::Error naming `what`.
std::vector<pipeline::Box3d> GroundTruthBoxes(const py::handle& array, const std::string& what) {
  const BoxRows a = BoxRowsOf(array, 7, what, "x, y, z, length, width, height, yaw");
  std::vector<pipeline::Box3d> boxes;
  for (py::ssize_t i = 0; i < a.shape(0); ++i) boxes.push_back(BoxOfRow(a, i));
  return boxes;
}

// One optional per-box list of the frame's dict (visible, classes, ego_points), as long as its
// ground truth. @throws codiff::Error naming the key and the frame.
template <class T>
std::vector<T> PerBox(const py::dict& frame, const char* key, std::size_t n, const T& fallback,
                      const std::string& where) {
  if (!frame.contains(key)) return std::vector<T>(n, fallback);
  std::vector<T> values;
  try {
    values = frame[key].cast<std::vector<T>>();
  } catch (const py::cast_error&) {
    throw MakeError(where, ": '", key, "': expected one value per ground-truth box");
  }
  if (values.size() != n) {
    throw MakeError(where, ": '", key, "': ", values.size(), " values for ", n,
                    " ground-truth boxes");
  }
  return values;
}

pipeline::EvalFrame FrameOf(const py::handle& item, std::size_t index) {
  const std::string where = "evaluate: frame " + std::to_string(index);
  if (!py::isinstance<py::dict>(item)) throw MakeError(where, ": expected a dict");
  const py::dict frame = py::reinterpret_borrow<py::dict>(item);
  static const std::vector<std::string> kKeys{"id",      "detections", "ground_truth",
                                              "visible", "classes",    "ego_points"};
  for (const auto& [key, value] : frame) {
    const std::string k = py::str(key).cast<std::string>();
    if (std::find(kKeys.begin(), kKeys.end(), k) == kKeys.end()) {
      std::string allowed;
      for (const std::string& known : kKeys) allowed += (allowed.empty() ? "" : ", ") + known;
      throw MakeError(where, ": unknown key '", k, "' (allowed: ", allowed, ")");
    }
  }
  if (!frame.contains("id") || !frame.contains("ground_truth")) {
    throw MakeError(where, ": needs 'id' and 'ground_truth'");
  }
  pipeline::EvalFrame out;
  out.id = py::str(frame["id"]).cast<std::string>();
  const std::string named = where + " ('" + out.id + "')";
  if (frame.contains("detections")) {
    for (const pipeline::Detection& d : BoxesOf(frame["detections"], named + ": 'detections'")) {
      out.detections.push_back({d.box, d.score});
    }
  }
  const std::vector<pipeline::Box3d> truth =
      GroundTruthBoxes(frame["ground_truth"], named + ": 'ground_truth'");
  const std::vector<bool> visible = PerBox(frame, "visible", truth.size(), true, named);
  const std::vector<std::string> classes =
      PerBox(frame, "classes", truth.size(), std::string(), named);
  const std::vector<int> ego_points = PerBox(frame, "ego_points", truth.size(), -1, named);
  for (std::size_t i = 0; i < truth.size(); ++i) {
    out.ground_truth.push_back({truth[i], visible[i], classes[i], ego_points[i]});
  }
  return out;
}

py::dict Evaluate(const py::list& frames, const std::vector<double>& iou,
                  const std::string& sorting, const std::string& invisible,
                  const std::optional<std::vector<double>>& range) {
  std::vector<pipeline::EvalFrame> parsed;
  for (std::size_t i = 0; i < frames.size(); ++i) parsed.push_back(FrameOf(frames[i], i));
  pipeline::EvalOptions options;
  options.iou_thresholds = iou;
  options.sorting = sorting;
  options.invisible = invisible;
  if (range) {
    if (range->size() != 4)
      throw MakeError("evaluate: range: expected [x_min, y_min, x_max, y_max]");
    options.range = pipeline::BevRange{(*range)[0], (*range)[1], (*range)[2], (*range)[3]};
  }
  pipeline::EvalResult result;
  {
    const py::gil_scoped_release release;
    result = pipeline::Evaluate(parsed, options);
  }
  py::dict out = py::module_::import("json").attr("loads")(result.Json());
  out["table"] = result.Table();
  return out;
}

}  // namespace

void BindEvaluate(py::module_& m) {
  m.def("evaluate", &Evaluate, py::arg("frames"),
        py::arg("iou") = std::vector<double>{0.3, 0.5, 0.7}, py::arg("sorting") = "global",
        py::arg("invisible") = "drop", py::arg("range") = py::none(),
        "AP as codiff eval computes it. frames: dicts of id, detections (N x 8: x y z l w h yaw "
        "score), ground_truth (M x 7), and per ground-truth box optionally visible, classes, "
        "ego_points; every box in the frame it is scored in (the ego's). Returns codiff eval's "
        "JSON (rows of bucket, iou, ap, ground_truth, detections, true_positives) and 'table'.");
}

}  // namespace codiff::python
