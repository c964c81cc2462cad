// libFuzzer target: the detector config stored in every weights file and checkpoint (the
// 'codiff_config' string beside the architecture tag) -> pipeline::ParseDetectorConfig, then the
// anchors it implies (what Detector::Load builds before any tensor). Reading the archive itself is
// libtorch's code and is not fuzzed here.

#include "pipeline/detector/anchors.h"
#include "pipeline/detector/detector_config.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace codiff::pipeline;
  return codiff::fuzz::RunParser(data, size, "fuzz.pt", [](const std::string& text) {
    const DetectorConfig config = ParseDetectorConfig(text, "fuzz.pt (codiff_config)");
    const Anchors anchors = MakeAnchors(config);
    codiff::fuzz::Check(
        anchors.count == config.head_nx() * config.head_ny() * config.anchors_per_cell(),
        "one anchor per head cell and yaw");
    codiff::fuzz::Check(
        ParseDetectorConfig(DetectorConfigToYaml(config), "fuzz.pt (rewritten)").head_nx() ==
            config.head_nx(),
        "the config round-trips");
  });
}
