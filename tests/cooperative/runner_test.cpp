// The online runner's stages, in process: SUMO and the LiDAR feed CooperativeRunner directly and
// the tests read its tally, cell by cell. Each expectation follows from what a stage must do,
// not from numbers it printed once: noise touches only what others send, a group of methods
// receives the same messages, no noise and no aligner place every sender exactly, a fixed delay
// makes every message that old.
#include "pipeline/cooperative/runner.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "pipeline/detector/detector.h"
#include "pipeline/frame_source.h"
#include "sim/base/error.h"
#include "sim/scenario.h"

namespace codiff::pipeline {
namespace {

using calib::AlignerKind;

constexpr double kDelayMs = 200.0;  // two ticks of 0.1 s

// One run for every check (a run takes ~12 s; ctest starts each TEST in a process of its own, so
// the checks share one TEST): the intersection (an RSU and two vehicles), seed 3, ticks 0, 5 and
// 10 evaluated, a fixed 200 ms delay, σ 0 and 0.4, aligners none and PCM.
// The same frames through a runner that holds each tick (HoldTicks) and fuses it on request:
// per (method, aligner, noise) the boxes FuseHeld gives with every message it let in, frame by
// frame, and what the held ticks said.
struct HeldRun {
  std::map<std::tuple<std::string, AlignerKind, int>, std::vector<std::vector<Detection>>> boxes;
  std::vector<CooperativeRunner::HeldReception> receptions;  // at σ 0.4
  std::vector<std::vector<Detection>> late_alone;            // late/none @ 0.4, no sender
  std::string error;  // FuseHeld's for a sender that sent nothing
};

void Hold(CooperativeRunner* held, HeldRun* out) {
  for (const std::string method : {"none", "late", "early"}) {
    for (const AlignerKind aligner : {AlignerKind::kNone, AlignerKind::kPcm}) {
      for (const int noise : {0, 1}) {
        std::vector<int> senders;
        for (const auto& m : held->Held(noise).messages) senders.push_back(m.sender);
        out->boxes[{method, aligner, noise}].push_back(
            held->FuseHeld(method, aligner, noise, senders));
      }
    }
  }
  out->late_alone.push_back(held->FuseHeld("late", AlignerKind::kNone, 1, {}));
  out->receptions.push_back(held->Held(1));
  try {
    held->FuseHeld("late", AlignerKind::kPcm, 0, {99});
  } catch (const Error& e) {
    out->error = e.what();
  }
}

HeldRun* held_run = nullptr;  // filled by RunOnce

CooperativeTally RunOnce() {
  sim::Scenario scenario =
      sim::LoadScenario(std::string(CODIFF_SOURCE_DIR) + "/tests/golden/intersection.yaml");
  scenario.frames = 11;
  scenario.channel.delay = "fixed";
  scenario.channel.delay_ms = kDelayMs;
  static const Detector detector =
      Detector::Load(std::string(CODIFF_SOURCE_DIR) + "/tests/golden/models/pointpillars_cpu.pt");
  CooperativeConfig config;
  config.methods = {"none", "late", "early"};
  config.aligners = {AlignerKind::kNone, AlignerKind::kPcm};
  config.noise_levels = {0.0, 0.4};
  CooperativeRunner runner(detector, scenario, config);
  CooperativeRunner held(detector, scenario, config);
  held.HoldTicks();
  runner.BeginEpisode("3");
  held.BeginEpisode("3");
  static HeldRun held_out;
  held_run = &held_out;
  SimulatedFrames source(scenario, 3, 5, runner.HistoryTicks());
  while (std::optional<CooperativeFrame> frame = source.Next()) {
    const bool evaluated = !frame->history_only;
    held.Process(*frame);
    runner.Process(std::move(*frame));
    if (evaluated) Hold(&held, &held_out);
  }
  for (const auto& [key, cell] : held.tally().cells) {  // a held tick is not scored
    EXPECT_TRUE(cell.frames.empty()) << key.method;
  }
  return runner.tally();
}

const CooperativeTally& Run() {
  static const CooperativeTally tally = RunOnce();
  return tally;
}

const CellTally& Cell(const std::string& method, std::optional<AlignerKind> aligner, double noise) {
  const CellTally* cell = Run().Find(method, aligner, noise);
  if (cell == nullptr) throw std::runtime_error("no cell " + method);
  return *cell;
}

bool SameBox(const Box3d& a, const Box3d& b) {
  return a.center == b.center && a.size == b.size && a.yaw == b.yaw;
}

std::vector<std::string> Ids(const CellTally& cell) {
  std::vector<std::string> ids;
  for (const EvalFrame& f : cell.frames) ids.push_back(f.id);
  return ids;
}

void EvaluatesTheScannedTicksNamedByEpisode() {
  EXPECT_EQ(Run().frames, 3);
  EXPECT_EQ(Run().episodes, std::set<std::string>{"3"});
  for (const auto& [key, cell] : Run().cells) {
    EXPECT_EQ(Ids(cell), (std::vector<std::string>{"3:0", "3:5", "3:10"})) << key.method;
  }
}

void EveryCellIsScoredAgainstTheSameGroundTruth() {
  const CellTally& reference = Cell("none", std::nullopt, 0.0);
  std::size_t boxes = 0;
  for (const auto& [key, cell] : Run().cells) {
    ASSERT_EQ(cell.frames.size(), reference.frames.size());
    for (std::size_t f = 0; f < cell.frames.size(); ++f) {
      const std::vector<GtBox>& a = cell.frames[f].ground_truth;
      const std::vector<GtBox>& b = reference.frames[f].ground_truth;
      ASSERT_EQ(a.size(), b.size()) << key.method;
      for (std::size_t i = 0; i < a.size(); ++i) {
        EXPECT_TRUE(SameBox(a[i].box, b[i].box) && a[i].visible == b[i].visible) << key.method;
      }
      boxes += a.size();
    }
  }
  EXPECT_GT(boxes, 0u);
}

void PoseNoiseChangesNothingTheEgoSeesAlone() {
  const CellTally& clean = Cell("none", std::nullopt, 0.0);
  const CellTally& noisy = Cell("none", std::nullopt, 0.4);
  std::size_t detections = 0;
  for (std::size_t f = 0; f < clean.frames.size(); ++f) {
    const std::vector<ScoredBox>& a = clean.frames[f].detections;
    const std::vector<ScoredBox>& b = noisy.frames[f].detections;
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_TRUE(SameBox(a[i].box, b[i].box) && a[i].score == b[i].score);
    }
    detections += a.size();
  }
  EXPECT_GT(detections, 0u);
}

void WithoutNoiseOrAlignerEverySenderIsPlacedExactly() {
  const PoseErrors& errors = Cell("late", AlignerKind::kNone, 0.0).pose_errors;
  ASSERT_GT(errors.senders, 0);
  for (const std::vector<double>* v : {&errors.before_m, &errors.after_m}) {
    for (const double e : *v) EXPECT_LT(e, 1e-6);
  }
  for (const std::vector<double>* v : {&errors.before_deg, &errors.after_deg}) {
    for (const double e : *v) EXPECT_LT(e, 1e-6);
  }
}

void WithoutAnAlignerTheReceivedPoseIsTheOneUsed() {
  const PoseErrors& errors = Cell("late", AlignerKind::kNone, 0.4).pose_errors;
  ASSERT_GT(errors.senders, 0);
  EXPECT_EQ(errors.after_m, errors.before_m);
  EXPECT_EQ(errors.after_deg, errors.before_deg);
  // σ 0.4 m on x and y: a relative pose error of zero has probability zero.
  for (const double e : errors.before_m) EXPECT_GT(e, 0.0);
}

void MethodsOfOneGroupReceiveTheSameMessages() {
  for (const AlignerKind aligner : {AlignerKind::kNone, AlignerKind::kPcm}) {
    for (const double noise : {0.0, 0.4}) {
      const CellTally& late = Cell("late", aligner, noise);
      const CellTally& early = Cell("early", aligner, noise);
      EXPECT_EQ(late.pose_errors.after_m, early.pose_errors.after_m);
      EXPECT_EQ(late.defence.honest, early.defence.honest);
      EXPECT_EQ(late.defence.honest_rejected, early.defence.honest_rejected);
      EXPECT_EQ(late.cost.messages, early.cost.messages);
    }
  }
}

void AFixedDelayMakesEveryFusedMessageThatOld() {
  for (const std::string method : {"late", "early"}) {
    const CellCost& cost = Cell(method, AlignerKind::kPcm, 0.4).cost;
    ASSERT_GT(cost.messages, 0) << method;
    EXPECT_NEAR(cost.age_ms / cost.messages, kDelayMs, 1e-9) << method;
  }
  // Ego-only fuses nothing.
  EXPECT_EQ(Cell("none", std::nullopt, 0.4).cost.messages, 0);
}

// A held tick fused on request gives exactly the boxes the run scores (the same stages), and its
// messages are what the run's fusion placed: the received pose, not the true one.
void AHeldTickFusesAsTheRunDoes() {
  Run();
  for (const auto& [key, frames] : held_run->boxes) {
    const auto& [method, aligner, noise] = key;
    const double sigma = noise == 0 ? 0.0 : 0.4;
    const CellTally& cell =
        Cell(method, method == "none" ? std::nullopt : std::optional(aligner), sigma);
    ASSERT_EQ(frames.size(), cell.frames.size()) << method;
    for (std::size_t f = 0; f < frames.size(); ++f) {
      const std::vector<ScoredBox>& scored = cell.frames[f].detections;
      ASSERT_EQ(frames[f].size(), scored.size()) << method << " frame " << f;
      for (std::size_t i = 0; i < scored.size(); ++i) {
        EXPECT_TRUE(SameBox(frames[f][i].box, scored[i].box)) << method << " frame " << f;
        EXPECT_EQ(frames[f][i].score, scored[i].score);
      }
    }
  }
  const CellTally& late = Cell("late", AlignerKind::kNone, 0.4);
  for (std::size_t f = 0; f < held_run->receptions.size(); ++f) {
    const CooperativeRunner::HeldReception& rx = held_run->receptions[f];
    EXPECT_EQ(rx.frame, late.frames[f].id);
    ASSERT_EQ(rx.truth.size(), late.frames[f].ground_truth.size());
    // The RSU and the other vehicle, once a message 200 ms old can exist (not at tick 0).
    if (f > 0) {
      ASSERT_GE(rx.messages.size(), 2u);
    }
    for (const auto& m : rx.messages) {
      EXPECT_NEAR(m.age_s, kDelayMs / 1000.0, 1e-9);
      EXPECT_FALSE(m.boxes.empty());
    }
    // With no sender, late fusion is the ego's boxes through the NMS they already passed:
    // ego-only's boxes.
    const std::vector<ScoredBox>& alone = Cell("none", std::nullopt, 0.4).frames[f].detections;
    ASSERT_EQ(held_run->late_alone[f].size(), alone.size());
    for (std::size_t i = 0; i < alone.size(); ++i) {
      EXPECT_TRUE(SameBox(held_run->late_alone[f][i].box, alone[i].box));
    }
  }
  // A sender the tick did not let in is refused by name.
  EXPECT_NE(held_run->error.find("agent 99 sent no message the ego let in at frame 3:10"),
            std::string::npos)
      << held_run->error;
}

TEST(CooperativeRunner, StagesOfOneRun) {
  {
    SCOPED_TRACE("EvaluatesTheScannedTicksNamedByEpisode");
    EvaluatesTheScannedTicksNamedByEpisode();
  }
  {
    SCOPED_TRACE("EveryCellIsScoredAgainstTheSameGroundTruth");
    EveryCellIsScoredAgainstTheSameGroundTruth();
  }
  {
    SCOPED_TRACE("PoseNoiseChangesNothingTheEgoSeesAlone");
    PoseNoiseChangesNothingTheEgoSeesAlone();
  }
  {
    SCOPED_TRACE("WithoutNoiseOrAlignerEverySenderIsPlacedExactly");
    WithoutNoiseOrAlignerEverySenderIsPlacedExactly();
  }
  {
    SCOPED_TRACE("WithoutAnAlignerTheReceivedPoseIsTheOneUsed");
    WithoutAnAlignerTheReceivedPoseIsTheOneUsed();
  }
  {
    SCOPED_TRACE("MethodsOfOneGroupReceiveTheSameMessages");
    MethodsOfOneGroupReceiveTheSameMessages();
  }
  {
    SCOPED_TRACE("AFixedDelayMakesEveryFusedMessageThatOld");
    AFixedDelayMakesEveryFusedMessageThatOld();
  }
  {
    SCOPED_TRACE("AHeldTickFusesAsTheRunDoes");
    AHeldTickFusesAsTheRunDoes();
  }
}

}  // namespace
}  // namespace codiff::pipeline
