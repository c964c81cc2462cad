// The Python module `codiff`: the testbed's library for Python users — step the world and read
// every agent's points as numpy arrays without copies, run studies with built-in methods and
// one's own side by side, fuse with the built-in building blocks. Errors are codiff.Error with
// the one-line message the command line prints.
#include <pybind11/pybind11.h>

#include <cmath>
#include <string>

#include "sim/base/error.h"
#include "sim/base/memory.h"
#include "tools/python/bindings.h"

namespace codiff::python {

py::array_t<double> PoseArray(const sim::PlanarPose& pose) {
  py::array_t<double> a(4);
  auto v = a.mutable_unchecked<1>();
  v(0) = pose.position.x(), v(1) = pose.position.y(), v(2) = pose.position.z(), v(3) = pose.yaw;
  return a;
}

py::array_t<double> BoxArray(const std::vector<pipeline::Detection>& boxes) {
  py::array_t<double> a({static_cast<py::ssize_t>(boxes.size()), py::ssize_t{8}});
  auto v = a.mutable_unchecked<2>();
  for (std::size_t i = 0; i < boxes.size(); ++i) {
    const pipeline::Box3d& b = boxes[i].box;
    const double row[8] = {b.center.x(), b.center.y(), b.center.z(), b.size.x(),
                           b.size.y(),   b.size.z(),   b.yaw,        boxes[i].score};
    for (int k = 0; k < 8; ++k) v(static_cast<py::ssize_t>(i), k) = row[k];
  }
  return a;
}

py::array_t<float> XyziArray(const lidar::PointCloud* cloud) {
  const auto n = static_cast<py::ssize_t>(cloud ? cloud->size() : 0);
  py::array_t<float> out({n, py::ssize_t{4}});
  auto o = out.mutable_unchecked<2>();
  for (py::ssize_t i = 0; i < n; ++i) {
    const auto k = static_cast<std::size_t>(i);
    o(i, 0) = cloud->x[k], o(i, 1) = cloud->y[k], o(i, 2) = cloud->z[k];
    o(i, 3) = cloud->intensity[k];
  }
  return out;
}

BoxRows BoxRowsOf(const py::handle& array, int columns, const std::string& what,
                  const char* layout) {
  BoxRows a;
  try {
    a = BoxRows::ensure(array);
  } catch (const py::error_already_set&) {
    a = {};
  }
  if (!a || a.ndim() != 2 || a.shape(1) != columns) {
    std::string shape = "no array of numbers";
    if (a) {
      shape = "shape (";
      for (py::ssize_t d = 0; d < a.ndim(); ++d) {
        shape += (d ? ", " : "") + std::to_string(a.shape(d));
      }
      shape += ")";
    }
    throw MakeError(what, ": expected boxes as an (N x ", columns, ") array of ", layout, ", got ",
                    shape);
  }
  const auto v = a.unchecked<2>();
  for (py::ssize_t i = 0; i < a.shape(0); ++i) {
    for (int k = 0; k < columns; ++k) {
      if (!std::isfinite(v(i, k))) {
        throw MakeError(what, ": box ", i, " has a non-finite value in column ", k);
      }
    }
  }
  return a;
}

pipeline::Box3d BoxOfRow(const BoxRows& rows, py::ssize_t i) {
  const auto v = rows.unchecked<2>();
  pipeline::Box3d b;
  b.center = {v(i, 0), v(i, 1), v(i, 2)};
  b.size = {v(i, 3), v(i, 4), v(i, 5)};
  b.yaw = v(i, 6);
  return b;
}

std::vector<pipeline::Detection> BoxesOf(const py::handle& array, const std::string& what) {
  const BoxRows a = BoxRowsOf(array, 8, what, "x, y, z, length, width, height, yaw, score");
  std::vector<pipeline::Detection> boxes;
  for (py::ssize_t i = 0; i < a.shape(0); ++i) {
    pipeline::Detection d;
    d.box = BoxOfRow(a, i);
    d.score = a.at(i, 7);
    boxes.push_back(d);
  }
  return boxes;
}

std::string YamlOf(const py::handle& object) {
  if (object.is_none()) return "";
  return py::module_::import("json").attr("dumps")(object).cast<std::string>();
}

}  // namespace codiff::python

PYBIND11_MODULE(codiff, m) {
  namespace py = pybind11;
  m.doc() =
      "codiff: a simulation-in-the-loop testbed for robust collaborative 3D object detection.\n"
      "World steps SUMO traffic and the ray-cast LiDAR; Study runs methods (built-in and your\n"
      "own) under pose noise, delay and attackers and scores them as `codiff run` does.";
  py::register_exception<codiff::Error>(m, "Error", PyExc_RuntimeError);
  // As codiff's main does (sim/base/memory.h): with glibc's defaults every large freed buffer
  // (a sweep's arrays, a BEV map) is unmapped and faulted in again page by page on the next
  // tick; stream_bench's C++ loop took 55 ms a tick so and 25 ms with the buffers kept.
  codiff::RetainLargeAllocations();
  codiff::python::BindWorld(m);
  codiff::python::BindChannel(m);
  codiff::python::BindStudy(m);
  codiff::python::BindDrive(m);
  codiff::python::BindEvaluate(m);
}
