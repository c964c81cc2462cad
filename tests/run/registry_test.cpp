// The method registry is open: a method registered at run time runs beside the built-in ones on
// the same frames, noise draws and delays, and what it is handed (FusionInput) is all late
// fusion needs: late fusion written against it scores box for box as the built-in late.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "pipeline/cooperative/fusion.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/run/run_episodes.h"
#include "sim/base/error.h"

namespace codiff::pipeline {
namespace {

const std::string kGolden = std::string(CODIFF_SOURCE_DIR) + "/tests/golden";

// Late fusion as a user would write it from what the registry hands over.
std::vector<Detection> LateAgain(const FusionInput& in) {
  std::vector<PlacedDetections> placed;
  for (const FusionInput::Sender& s : in.senders) placed.push_back({s.pose, s.boxes});
  return LateFusion(in.ego_pose, *in.ego_boxes, placed, *in.postprocess);
}

void RegisterOnce() {
  if (FindCooperativeMethod("late-again") != nullptr) return;
  MethodInfo m;
  m.name = "late-again";
  m.message = MessageKind::kBoxes;
  m.summary = "late fusion, registered at run time";
  m.fuse = LateAgain;
  RegisterCooperativeMethod(m);
}

TEST(MethodRegistry, ARegisteredLateFusionScoresAsTheBuiltInOne) {
  RegisterOnce();
  RunSpec spec;
  spec.scenario = kGolden + "/intersection.yaml";
  spec.seeds = {3};
  spec.frames = 11;
  spec.scan_every = 5;
  spec.delay_ms = 100;
  spec.models.detector = kGolden + "/models/pointpillars_cpu.pt";
  spec.cooperative.methods = {"none", "late", "late-again"};
  spec.cooperative.noise_levels = {0.0, 0.4};
  const RunOutcome outcome = RunEpisodes(spec, {});
  const CooperativeTally& tally = outcome.tally;
  int boxes = 0;
  for (const calib::AlignerKind aligner : spec.cooperative.aligners) {
    for (const double noise : spec.cooperative.noise_levels) {
      const CellTally* late = tally.Find("late", aligner, noise);
      const CellTally* again = tally.Find("late-again", aligner, noise);
      ASSERT_TRUE(late != nullptr && again != nullptr);
      ASSERT_EQ(late->frames.size(), again->frames.size());
      EXPECT_EQ(late->cost.messages, again->cost.messages);
      EXPECT_EQ(late->cost.bits, again->cost.bits);
      EXPECT_EQ(late->defence.honest, again->defence.honest);
      for (std::size_t f = 0; f < late->frames.size(); ++f) {
        const std::vector<ScoredBox>& a = late->frames[f].detections;
        const std::vector<ScoredBox>& b = again->frames[f].detections;
        ASSERT_EQ(a.size(), b.size()) << "frame " << late->frames[f].id;
        for (std::size_t i = 0; i < a.size(); ++i) {
          EXPECT_EQ(a[i].box.center, b[i].box.center);
          EXPECT_EQ(a[i].box.yaw, b[i].box.yaw);
          EXPECT_EQ(a[i].score, b[i].score);
        }
        boxes += static_cast<int>(a.size());
      }
    }
  }
  EXPECT_GT(boxes, 0);  // the comparison compared something
  // In the report it is a method like the others, listed after the built-in ones.
  const CooperativeReport report =
      MakeCooperativeReport(tally, outcome.options, outcome.description, outcome.settings);
  EXPECT_EQ(report.rows.back().method, "late-again");
}

TEST(MethodRegistry, RefusesATakenNameNothingToFuseAndNoFunction) {
  RegisterOnce();
  const auto error_of = [](MethodInfo m) {
    try {
      RegisterCooperativeMethod(std::move(m));
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  MethodInfo m;
  m.name = "late-again";
  m.message = MessageKind::kBoxes;
  m.fuse = LateAgain;
  EXPECT_EQ(error_of(m), "method registry: 'late-again' is taken");
  m.name = "mine";
  m.message = MessageKind::kNothing;
  EXPECT_EQ(error_of(m),
            "method registry: 'mine' must fuse what its senders send: boxes, points or features");
  m.message = MessageKind::kPoints;
  m.fuse = nullptr;
  EXPECT_EQ(error_of(m), "method registry: 'mine' has no fuse function");
  m.name = "a b";
  EXPECT_NE(error_of(m).find("[A-Za-z0-9_.-]"), std::string::npos);
  EXPECT_EQ(FindCooperativeMethod("mine"), nullptr);
  // A feature method may be registered too: the runner hands it the warped maps
  // (FusionInput::maps; tests/python/test_torchscript.py runs one).
  m.name = "mine-features";
  m.message = MessageKind::kFeatures;
  m.fuse = LateAgain;
  EXPECT_EQ(error_of(m), "accepted");
  ASSERT_NE(FindCooperativeMethod("mine-features"), nullptr);
  EXPECT_EQ(FindCooperativeMethod("mine-features")->message, MessageKind::kFeatures);
}

}  // namespace
}  // namespace codiff::pipeline
