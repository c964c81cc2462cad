// libFuzzer target: one OPV2V / V2XSet agent YAML (<cav>/%06d.yaml) ->
// pipeline::ParseOpv2vAgentYaml, the part of ReadOpv2vScenario that reads it. The agent id comes
// from the input's length, so both CAVs and RSUs are exercised. Every vehicle it accepts must be
// finite with positive sizes.

#include <cmath>
#include <map>

#include "pipeline/opv2v.h"
#include "tests/fuzz/fuzz_input.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace codiff;
  return fuzz::RunParser(data, size, "fuzz.yaml", [size](const std::string& text) {
    std::map<int, sim::Actor> actors;
    const int id = size % 2 == 0 ? 1 : -1;
    const pipeline::AgentFrame agent =
        pipeline::ParseOpv2vAgentYaml(text, "fuzz.yaml", id, &actors);
    fuzz::Check(agent.lidar.position.allFinite() && std::isfinite(agent.lidar.yaw), "finite pose");
    for (const auto& [uid, actor] : actors) {
      fuzz::Check(actor.center.allFinite() && std::isfinite(actor.yaw), "finite vehicle");
      fuzz::Check((actor.size.array() > 0).all(), "positive vehicle sizes");
    }
  });
}
