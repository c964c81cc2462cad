// libFuzzer target: the detector config stored in every weights file and checkpoint (the
// 'codiff_config' string beside the architecture tag) -> pipeline::ParseDetectorConfig, then the
// heatmap targets it implies for one box (what training builds before any tensor). Reading the
// archive itself is libtorch's code and is not fuzzed here.

#include "pipeline/detector/center_head.h"
#include "pipeline/detector/detector_config.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace codiff::pipeline;
  return codiff::fuzz::RunParser(data, size, "fuzz.pt", [](const std::string& text) {
    const DetectorConfig config = ParseDetectorConfig(text, "fuzz.pt (codiff_config)");
    TrainingBox box;
    box.box.center = {0.5 * (config.grid.x_min + config.grid.x_max),
                      0.5 * (config.grid.y_min + config.grid.y_max), 0.8};
    box.box.size = {5.0, 1.8, 1.5};
    box.points = config.loss.min_points;
    box.cls = codiff::sim::ActorClass::kCar;
    if (config.head.GroupOf(box.cls) >= 0) {
      const HeadTargets t = BuildTargets(config, {box});
      codiff::fuzz::Check(t.heatmap.size() == static_cast<std::size_t>(config.groups()) *
                                                  config.head_nx() * config.head_ny(),
                          "one heatmap cell per group and head cell");
    }
    codiff::fuzz::Check(
        ParseDetectorConfig(DetectorConfigToYaml(config), "fuzz.pt (rewritten)").head_nx() ==
            config.head_nx(),
        "the config round-trips");
  });
}
