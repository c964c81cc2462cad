#pragma once
// The parts of the Python module `codiff` (module.cpp puts them together): each Bind* adds its
// classes and functions to the module.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>
#include <vector>

#include "lidar/point_cloud.h"
#include "pipeline/detector/detector.h"
#include "sim/world_state.h"

namespace codiff::python {

namespace py = pybind11;

/// World, Tick, Agent, Actors: the simulation stepped from Python (world.cpp).
void BindWorld(py::module_& m);
/// Study and its methods, nms, to_ego, points_to_ego (study.cpp).
void BindStudy(py::module_& m);
/// Channel, Messages, Message, fuse, Detector: what the ego receives, fused by any built-in
/// method (channel.cpp).
void BindChannel(py::module_& m);
/// Drive: codiff drive's closed-loop study, with Python methods as perception sources (drive.cpp).
void BindDrive(py::module_& m);
/// Registers the Python function `fn(ego, messages) -> boxes` as the cooperative method `name`
/// (message "boxes" or "points"), or rebinds a Python method of that name (study.cpp).
/// @throws codiff::Error for a built-in name or another message kind.
void AddPythonMethod(const std::string& name, const py::function& fn, const std::string& message,
                     const std::string& summary);
/// evaluate: codiff eval's AP on frames built in Python (evaluate.cpp).
void BindEvaluate(py::module_& m);

/// A planar pose as the numpy array [x, y, z, yaw] (m, rad; yaw counter-clockwise from x).
py::array_t<double> PoseArray(const sim::PlanarPose& pose);

/// Boxes as Python sees them: an (N × 8) float64 array of x, y, z, length, width, height, yaw
/// and score, in the frame the boxes are in.
py::array_t<double> BoxArray(const std::vector<pipeline::Detection>& boxes);

/// A sweep as one (N × 4) float32 array of x, y, z, intensity (a copy); (0 × 4) for null.
py::array_t<float> XyziArray(const lidar::PointCloud* cloud);

/// An array-like of boxes as rows of doubles.
using BoxRows = py::array_t<double, py::array::c_style | py::array::forcecast>;
/// `array` as an (N × `columns`) array of finite doubles; `layout` names the columns in errors.
/// @throws codiff::Error naming `what` for another shape or a non-finite value.
BoxRows BoxRowsOf(const py::handle& array, int columns, const std::string& what,
                  const char* layout);

/// Row `i` of BoxRowsOf's array as a box: x, y, z, length, width, height, yaw.
pipeline::Box3d BoxOfRow(const BoxRows& rows, py::ssize_t i);

/// The boxes of an (N × 8) array-like (BoxArray's layout). `what` names it in errors.
/// @throws codiff::Error for another shape or a non-finite value, naming `what`.
std::vector<pipeline::Detection> BoxesOf(const py::handle& array, const std::string& what);

/// `object` (a dict, or None) as YAML text: JSON, which YAML reads. "" for None.
std::string YamlOf(const py::handle& object);

}  // namespace codiff::python
