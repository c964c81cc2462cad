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

TEST(SimulatedFrames, ScansTheTicksADelayedMessageComesFromAsHistory) {
  sim::Scenario scenario =
      sim::LoadScenario(std::string(CODIFF_SOURCE_DIR) + "/scenarios/intersection.yaml");
  scenario.frames = 11;  // ticks 0..10: evaluated 0, 5, 10; with 2 ticks of history 3, 4, 8, 9
  SimulatedFrames source(scenario, -1, 5, 2);
  EXPECT_EQ(source.size(), 3);  // evaluated frames
  std::vector<std::int64_t> evaluated, history;
  while (std::optional<CooperativeFrame> frame = source.Next()) {
    (frame->history_only ? history : evaluated).push_back(frame->tick);
  }
  EXPECT_EQ(evaluated, (std::vector<std::int64_t>{0, 5, 10}));
  EXPECT_EQ(history, (std::vector<std::int64_t>{3, 4, 8, 9}));
  // History as long as the stride: every tick is scanned.
  SimulatedFrames dense(scenario, -1, 2, 1);
  std::int64_t ticks = 0;
  while (dense.Next()) ++ticks;
  EXPECT_EQ(ticks, 11);
}

}  // namespace
}  // namespace codiff::pipeline
