// libFuzzer target: scenario YAML text -> sim::ParseScenario (parse + validation), with paths
// resolved against the shipped scenarios/ folder. An accepted scenario must round-trip: its
// effective YAML (ToYaml, written beside every output) parses back to the same YAML.

#include "sim/scenario.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace codiff::sim;
  const std::string base = std::string(CODIFF_SOURCE_DIR) + "/scenarios";
  return codiff::fuzz::RunParser(data, size, "fuzz.yaml", [&](const std::string& text) {
    const Scenario scenario = ParseScenario(text, "fuzz.yaml", base);
    const std::string yaml = ToYaml(scenario);
    const Scenario again = ParseScenario(yaml, "fuzz.yaml (effective)", base);
    codiff::fuzz::Check(ToYaml(again) == yaml, "ToYaml(ParseScenario(ToYaml(s))) == ToYaml(s)");
  });
}
