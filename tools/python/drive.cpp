// codiff.Drive: codiff drive's closed-loop study from Python (pipeline/drive/drive_study.h), with
// the user's own methods as perception sources beside the oracles and the built-in methods: the
// planner drives the ego from what each one perceives, and SUMO counts the crashes.
//
//   drive = codiff.Drive("scenarios/drive/crossing.yaml", sources=["truth-all", "none"],
//                        seeds=[11, 12])
//   drive.add_method("mine", lambda ego, messages: ego.boxes)   # a source named "mine"
//   print(drive.run()["table"])
#include <pybind11/stl.h>

#include <string>
#include <vector>

#include "pipeline/drive/drive_study.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "tools/python/bindings.h"
#include "tools/shipped.h"

namespace codiff::python {

namespace {

class Drive {
 public:
  Drive(const std::string& scenario, const std::vector<std::string>& sources,
        const std::vector<std::int64_t>& seeds, std::optional<int> frames, const std::string& video,
        const py::kwargs& settings) {
    spec_.scenario = scenario;
    spec_.sources = sources;
    spec_.seeds = seeds;
    spec_.frames = frames;
    spec_.video = video;
    spec_.run.cooperative.noise_levels = {0.0};
    for (const char* key : {"scenario", "seeds", "frames", "methods", "aligners", "scan_every"}) {
      if (settings.contains(key)) {
        throw MakeError("Drive: ", key,
                        ": not a setting of a drive study (sources name the "
                        "methods and aligners; the scene, seeds and frames are arguments)");
      }
    }
    if (settings.size() > 0) {
      config::OverlayConfigText(YamlOf(settings), "Drive settings", &spec_.run);
    }
  }

  void AddMethod(const std::string& name, const py::function& fn, const std::string& message,
                 const std::string& aligner) {
    AddPythonMethod(name, fn, message, "");
    const std::string source = aligner == "none" ? name : name + "/" + aligner;
    if (std::find(spec_.sources.begin(), spec_.sources.end(), source) == spec_.sources.end()) {
      spec_.sources.push_back(source);
    }
  }

  py::dict Run(bool progress) {
    pipeline::RunOptions options;
    options.find_shipped = tools::ShippedWeightsForRun;
    options.where = pipeline::SpecSource::Yaml("Drive");
    spec_.progress_bars = progress;
    pipeline::drive::DriveReport report;
    {
      const py::gil_scoped_release release;  // Python sources take it back when called
      report = pipeline::drive::RunDriveStudy(spec_, options);
    }
    py::dict result = py::module_::import("json").attr("loads")(report.Json());
    result["table"] = report.Table();
    return result;
  }

  const std::vector<std::string>& sources() const { return spec_.sources; }

 private:
  pipeline::drive::DriveStudySpec spec_;
};

}  // namespace

void BindDrive(py::module_& m) {
  py::class_<Drive>(m, "Drive",
                    "Drive(scenario, sources=[...], seeds=[], frames=None, video='', "
                    "**settings): codiff drive's closed-loop study. sources: truth-all, "
                    "truth-visible, blind, none, METHOD or METHOD/ALIGNER (METHOD+late/ALIGNER: "
                    "late fusion's boxes beyond a grid method's reach); settings: the method "
                    "sources' run settings (weights, fusion_weights, noise: [one level], "
                    "delay_ms, attackers, defence, threads).")
      .def(py::init<const std::string&, const std::vector<std::string>&,
                    const std::vector<std::int64_t>&, std::optional<int>, const std::string&,
                    const py::kwargs&>(),
           py::arg("scenario"), py::arg("sources") = std::vector<std::string>{"truth-all", "none"},
           py::arg("seeds") = std::vector<std::int64_t>{}, py::arg("frames") = py::none(),
           py::arg("video") = "")
      .def("add_method", &Drive::AddMethod, py::arg("name"), py::arg("fn"),
           py::arg("message") = "boxes", py::arg("aligner") = "none",
           "Adds fn(ego, messages) -> (N x 8) boxes in the ego's frame (as Study.add_method) "
           "as the perception source NAME (NAME/ALIGNER with an aligner).")
      .def("run", &Drive::Run, py::arg("progress") = false,
           "Runs every seed x source; the report codiff drive --out writes, with 'table'.")
      .def_property_readonly("sources", &Drive::sources);
}

}  // namespace codiff::python
