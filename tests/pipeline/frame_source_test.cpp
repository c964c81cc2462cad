// A live frame source yields exactly the ticks it announces, each with every agent's sweep.
#include "pipeline/frame_source.h"

#include <gtest/gtest.h>

#include <vector>

namespace codiff::pipeline {
namespace {

TEST(SimulatedFrames, YieldsEveryNthTickAndStopsAtTheEnd) {
  sim::Scenario scenario =
      sim::LoadScenario(std::string(CODIFF_SOURCE_DIR) + "/scenarios/intersection.yaml");
  scenario.frames = 5;  // ticks 0..4: scans at 0, 2, 4
  SimulatedFrames source(scenario, -1, 2);
  EXPECT_EQ(source.size(), 3);
  std::vector<std::int64_t> ticks;
  while (std::optional<CooperativeFrame> frame = source.Next()) {
    ticks.push_back(frame->tick);
    ASSERT_EQ(frame->agents.size(), 3u);  // 2 vehicles + 1 RSU
    for (const AgentFrame& agent : frame->agents) EXPECT_GT(agent.cloud.size(), 1000u);
  }
  EXPECT_EQ(ticks, (std::vector<std::int64_t>{0, 2, 4}));

  scenario.frames = 4;  // ticks 0..3: scans at 0 and 2 only
  SimulatedFrames shorter(scenario, -1, 2);
  int count = 0;
  while (shorter.Next()) ++count;
  EXPECT_EQ(count, shorter.size());
}

}  // namespace
}  // namespace codiff::pipeline
