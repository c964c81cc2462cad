#include "pipeline/evaluator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "sim/base/error.h"
#include "tests/error_text.h"

namespace codiff::pipeline {
namespace {

Box3d Box(double x, double y, double l, double w, double yaw = 0.0) {
  Box3d b;
  b.center = {x, y, -1.0};
  b.size = {l, w, 1.5};
  b.yaw = yaw;
  return b;
}

TEST(BevIou, ClosedForms) {
  EXPECT_NEAR(BevIou(Box(3, 4, 4, 2, 0.7), Box(3, 4, 4, 2, 0.7)), 1.0, 1e-12);
  // Shifted by half its length: overlap 2 x 2 = 4 of union 8 + 8 - 4.
  EXPECT_NEAR(BevIou(Box(0, 0, 4, 2), Box(2, 0, 4, 2)), 4.0 / 12.0, 1e-12);
  // A 2 x 2 square and itself turned by 45°: the overlap is a regular octagon of area
  // 2 a² (√2 - 1) = 8 (√2 - 1).
  const double octagon = 8.0 * (std::sqrt(2.0) - 1.0);
  EXPECT_NEAR(BevIou(Box(0, 0, 2, 2), Box(0, 0, 2, 2, M_PI / 4)), octagon / (8.0 - octagon), 1e-12);
  // Turned by 90°: a 4 x 2 and a 2 x 4 overlap in a 2 x 2 square.
  EXPECT_NEAR(BevIou(Box(0, 0, 4, 2), Box(0, 0, 4, 2, M_PI / 2)), 4.0 / 12.0, 1e-12);
  // Contained, disjoint, degenerate.
  EXPECT_NEAR(BevIou(Box(0, 0, 4, 4), Box(0.5, 0.5, 1, 1, 0.3)), 1.0 / 16.0, 1e-12);
  EXPECT_EQ(BevIou(Box(0, 0, 4, 2), Box(10, 0, 4, 2)), 0.0);
  EXPECT_EQ(BevIou(Box(0, 0, 0, 2), Box(0, 0, 4, 2)), 0.0);
  // Touching corners only.
  EXPECT_NEAR(BevIou(Box(0, 0, 2, 2), Box(2, 2, 2, 2)), 0.0, 1e-12);
}

EvalFrame Frame(const std::string& id, std::vector<ScoredBox> dets, std::vector<GtBox> gt) {
  return {id, std::move(dets), std::move(gt)};
}

TEST(Evaluate, HandMadeFramesWithKnownAp) {
  const GtBox g1{Box(10, 0, 4, 2), true, {}};
  const GtBox g2{Box(20, 5, 4, 2), true, {}};
  // Perfect: AP 1 at every threshold.
  EvalResult perfect = Evaluate({Frame("a", {{g1.box, 0.9}, {g2.box, 0.8}}, {g1, g2})});
  for (const double t : {0.3, 0.5, 0.7}) EXPECT_DOUBLE_EQ(perfect.Ap(t).value(), 1.0);
  // A false positive scored above the true one: precision 1/2 at recall 1 -> AP 0.5.
  EXPECT_DOUBLE_EQ(
      Evaluate({Frame("a", {{Box(50, 9, 4, 2), 0.9}, {g1.box, 0.5}}, {g1})}).Ap(0.5).value(), 0.5);
  // Below it: AP stays 1.
  EXPECT_DOUBLE_EQ(
      Evaluate({Frame("a", {{g1.box, 0.9}, {Box(50, 9, 4, 2), 0.5}}, {g1})}).Ap(0.5).value(), 1.0);
  // A box shifted by 1 m (IoU 3/5 = 0.6): a hit at 0.3 and 0.5, a miss at 0.7.
  const EvalResult shifted = Evaluate({Frame("a", {{Box(11, 0, 4, 2), 0.9}}, {g1})});
  EXPECT_DOUBLE_EQ(shifted.Ap(0.5).value(), 1.0);
  EXPECT_DOUBLE_EQ(shifted.Ap(0.7).value(), 0.0);
  // Missed ground truth still counts: recall 1/2 -> AP 0.5.
  EXPECT_DOUBLE_EQ(
      Evaluate({Frame("a", {{g1.box, 0.9}}, {g1}), Frame("b", {}, {g2})}).Ap(0.5).value(), 0.5);
  // Invisible ground truth is not counted; a detection on it is a false positive.
  const GtBox hidden{Box(30, 0, 4, 2), false, {}};
  EXPECT_DOUBLE_EQ(
      Evaluate({Frame("a", {{g1.box, 0.5}, {hidden.box, 0.9}}, {g1, hidden})}).Ap(0.5).value(),
      0.5);
  // One detection cannot take two boxes.
  EXPECT_DOUBLE_EQ(Evaluate({Frame("a", {{g1.box, 0.9}}, {g1, g1})}).Ap(0.5).value(), 0.5);
}

TEST(Evaluate, GlobalAndLocalSortingDiffer) {
  // Frame 1: a true positive at score 0.3. Frame 2: a false positive at score 0.9.
  const GtBox g1{Box(10, 0, 4, 2), true, {}};
  const GtBox g2{Box(20, 5, 4, 2), true, {}};
  const std::vector<EvalFrame> frames{Frame("1", {{g1.box, 0.3}}, {g1}),
                                      Frame("2", {{Box(40, -8, 4, 2), 0.9}}, {g2})};
  EvalOptions options;
  // Global: FP then TP -> recall 1/2 at precision 1/2 -> AP 0.25.
  EXPECT_DOUBLE_EQ(Evaluate(frames, options).Ap(0.5).value(), 0.25);
  // Local (OpenCOOD): frame order, TP then FP -> recall 1/2 at precision 1 -> AP 0.5.
  options.sorting = "local";
  EXPECT_DOUBLE_EQ(Evaluate(frames, options).Ap(0.5).value(), 0.5);
}

TEST(Evaluate, DistanceBucketsAndRange) {
  const GtBox near{Box(10, 0, 4, 2), true, {}};
  const GtBox far{Box(60, 0, 4, 2), true, {}};
  const EvalResult r = Evaluate({Frame("a", {{near.box, 0.9}}, {near, far})});
  EXPECT_DOUBLE_EQ(r.Ap(0.5, "0-30").value(), 1.0);
  EXPECT_DOUBLE_EQ(r.Ap(0.5, "50+").value(), 0.0);
  EXPECT_DOUBLE_EQ(r.Ap(0.5).value(), 0.5);
  EvalOptions ranged;
  ranged.range = BevRange{-40, -40, 40, 40};  // the far box is out
  EXPECT_DOUBLE_EQ(Evaluate({Frame("a", {{near.box, 0.9}}, {near, far})}, ranged).Ap(0.5).value(),
                   1.0);
  EXPECT_NE(r.Table().find("0-30"), std::string::npos);
  EXPECT_NE(r.Csv().find("all,0.5,0.5,2,1,1,global"), std::string::npos) << r.Csv();
  EXPECT_NE(r.Json().find("\"sorting\": \"global\""), std::string::npos);
}

TEST(Evaluate, OcclusionBucketsByTheEgosOwnPoints) {
  // Three cars the ego sees with 0, 5 and 50 points (the first only through its partners), a
  // false positive scoring highest, true positives on the first and the third. In a bucket the
  // other buckets' boxes are don't-care, and every other detection is a false positive.
  const GtBox hidden{Box(10, 0, 4, 2), true, "car", 0};
  const GtBox sparse{Box(20, 0, 4, 2), true, "car", 5};
  const GtBox clear{Box(0, 10, 4, 2), true, "car", 50};
  const std::vector<EvalFrame> frames{
      Frame("a", {{Box(-20, 0, 4, 2), 0.95}, {hidden.box, 0.9}, {clear.box, 0.7}},
            {hidden, sparse, clear})};
  const EvalResult r = Evaluate(frames);
  EXPECT_DOUBLE_EQ(r.Ap(0.5, "ego:0").value(), 0.5);    // FP, TP: precision 1/2 at recall 1
  EXPECT_DOUBLE_EQ(r.Ap(0.5, "ego:1-9").value(), 0.0);  // only the FP counts
  EXPECT_DOUBLE_EQ(r.Ap(0.5, "ego:10+").value(), 0.5);  // FP, (don't-care), TP
  EXPECT_NEAR(r.Ap(0.5).value(), 2.0 / 3.0 * 2.0 / 3.0, 1e-12);  // recall 2/3 at precision 2/3
  for (const ApRow& row : r.rows) {
    if (row.bucket.rfind("ego:", 0) == 0) {
      EXPECT_EQ(row.ground_truth, 1) << row.bucket;
    }
  }
  // Not known (-1, e.g. a dataset's ground truth): no occlusion rows at all.
  const GtBox unknown{Box(10, 0, 4, 2), true, "car"};
  for (const ApRow& row : Evaluate({Frame("b", {}, {unknown})}).rows) {
    EXPECT_EQ(row.bucket.rfind("ego:", 0), std::string::npos) << row.bucket;
  }
  EvalOptions bad;
  bad.ego_point_edges = {0, 10, 10};
  EXPECT_THROW(Evaluate(frames, bad), Error);
}

TEST(BoxErrors, SignedOffsetsShowAFrameMistakeThatBevIouDoesNotSee) {
  // Three matched cars, every detection 1.7 m too high (a sensor height left in) and shifted
  // 0.1, 0.2, 0.3 m along x; BEV IoU still matches them all.
  std::vector<EvalFrame> frames{Frame("a", {}, {})};
  for (int i = 0; i < 3; ++i) {
    ScoredBox d{Box(10.0 * i + 0.1 * (i + 1), 0, 4, 2), 0.9 - 0.1 * i};
    d.box.center.z() += 1.7;
    frames[0].detections.push_back(d);
    frames[0].ground_truth.push_back({Box(10.0 * i, 0, 4, 2), true, "car"});
  }
  const BoxErrors e = MeasureBoxErrors(frames);
  EXPECT_EQ(e.matched, 3);
  EXPECT_NEAR(e.median_offset_x_m, 0.2, 1e-9);
  EXPECT_NEAR(e.median_offset_y_m, 0.0, 1e-12);
  EXPECT_NEAR(e.median_offset_z_m, 1.7, 1e-9);
}

TEST(BoxErrors, HeadingErrorsOverTheFullCircleAndFlips) {
  // Four matched cars: heading errors 0°, 2°, 4° and a 180° flip (IoU 1 either way), and a
  // detection far from any box.
  const double deg = M_PI / 180;
  std::vector<EvalFrame> frames{
      Frame("a", {{Box(0, 0, 4, 2, 0.0), 0.9}, {Box(10, 0, 4, 2, 2 * deg), 0.8}},
            {{Box(0, 0, 4, 2), true, "car"}, {Box(10, 0, 4, 2), true, "car"}}),
      Frame(
          "b",
          {{Box(0, 0, 4, 2, 4 * deg), 0.7}, {Box(10, 0, 4, 2, M_PI), 0.6}, {Box(40, 0, 4, 2), 0.5}},
          {{Box(0, 0, 4, 2), true, "bus"}, {Box(10, 0, 4, 2), true, "car"}})};
  const BoxErrors e = MeasureBoxErrors(frames);
  EXPECT_EQ(e.matched, 4);
  EXPECT_NEAR(e.median_heading_deg, 3.0, 1e-9);  // of 0, 2, 4, 180
  EXPECT_NEAR(e.flip_rate, 0.25, 1e-12);
  EXPECT_NEAR(e.median_centre_m, 0.0, 1e-12);
  EXPECT_NEAR(e.median_offset_z_m, 0.0, 1e-12);
  // Recall by class at score >= 0.3: every box found; at >= 0.65 the bus (0.7) and the first
  // two cars (0.9, 0.8) but not the flipped one (0.6).
  const std::vector<ClassRecall> all = RecallByClass(frames, 0.5, 0.3);
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].cls, "bus");
  EXPECT_EQ(all[1].found, 3);
  const std::vector<ClassRecall> strict = RecallByClass(frames, 0.5, 0.65);
  EXPECT_EQ(strict[0].found, 1);
  EXPECT_EQ(strict[1].found, 2);
  EXPECT_NEAR(strict[1].recall(), 2.0 / 3.0, 1e-12);
}

TEST(BootstrapAp, ResamplesEpisodesAndComparesOnTheSameFrames) {
  // Episode "1": every box found; episode "2": none found. AP over both lies between.
  std::vector<EvalFrame> frames, baseline;
  for (const char* episode : {"1", "2"}) {
    for (int tick = 0; tick < 3; ++tick) {
      const std::string id = std::string(episode) + ":" + std::to_string(tick);
      const std::vector<GtBox> gt{{Box(0, 0, 4, 2), true, "car"}};
      const bool found = std::string(episode) == "1";
      frames.push_back(Frame(
          id, found ? std::vector<ScoredBox>{{Box(0, 0, 4, 2), 0.9}} : std::vector<ScoredBox>{},
          gt));
      baseline.push_back(Frame(id, {}, gt));
    }
  }
  EXPECT_EQ(EpisodeOf("21:340"), "21");
  EXPECT_EQ(EpisodeOf("340"), "340");
  const ApInterval a = BootstrapAp(frames, 0.5);
  EXPECT_EQ(a.episodes, 2);
  EXPECT_NEAR(a.value.value(), 0.5, 1e-12);  // recall 1/2 at precision 1
  // Resamples are {1,1} (AP 1), {2,2} (0) or mixed (0.5): the interval spans [0, 1].
  EXPECT_NEAR(a.low, 0.0, 1e-12);
  EXPECT_NEAR(a.high, 1.0, 1e-12);
  EXPECT_EQ(BootstrapAp(frames, 0.5).low, a.low);  // seeded
  // Against itself the difference is exactly 0 in every resample; against a method that finds
  // nothing it is AP itself.
  const ApInterval same = BootstrapAp(frames, 0.5, {}, &frames);
  EXPECT_EQ(same.value, 0.0);
  EXPECT_EQ(same.low, 0.0);
  EXPECT_EQ(same.high, 0.0);
  EXPECT_NEAR(BootstrapAp(frames, 0.5, {}, &baseline).value.value(), 0.5, 1e-12);
  std::vector<EvalFrame> other = baseline;
  other.pop_back();
  EXPECT_THROW(BootstrapAp(frames, 0.5, {}, &other), Error);
}

// Three decimals, more where an interval that excludes 0 would otherwise end at -0.000 beside
// a verdict of "worse".
TEST(FormatDifference, AddsDigitsUntilTheIntervalDoesNotReadAsZero) {
  EXPECT_EQ(FormatDifference({0.0124, 0.0041, 0.0203, 3}), "+0.012 [+0.004, +0.020]");
  EXPECT_EQ(FormatDifference({-0.024, -0.025, 0.002, 3}), "-0.024 [-0.025, +0.002]");
  const ApInterval tiny{-0.00032, -0.00041, -0.00012, 3};
  EXPECT_STREQ(DifferenceVerdict(tiny), "worse");
  EXPECT_EQ(FormatDifference(tiny), "-0.0003 [-0.0004, -0.0001]");
  EXPECT_EQ(FormatDifference({-0.006, -0.017, -0.0002, 3}), "-0.0060 [-0.0170, -0.0002]");
  EXPECT_EQ(FormatDifference({0.0, 0.0, 0.0, 3}), "+0.000 [+0.000, +0.000]");  // a tie
  EXPECT_EQ(FormatDifference({0.0000004, 0.0000001, 0.0000007, 3}),
            "+0.000000 [+0.000000, +0.000001]");  // six decimals at most
}

// Regression: AP over no ground truth (an empty range or bucket, every box invisible) was 0 and
// read as 0.0000 beside real APs; with no box to find, AP is undefined: no number anywhere.
TEST(Evaluate, APOverNoGroundTruthIsNoNumber) {
  const GtBox near{Box(10, 0, 4, 2), true, {}};
  // A true positive within 30 m and a false positive at 40 m: no box in 30-50 or 50+.
  const EvalResult r = Evaluate({Frame("a", {{near.box, 0.9}, {Box(40, 0, 4, 2), 0.5}}, {near})});
  EXPECT_EQ(r.Ap(0.5, "30-50"), std::nullopt);
  EXPECT_EQ(r.Ap(0.5, "50+"), std::nullopt);
  EXPECT_EQ(r.Ap(0.5, "0-30"), 1.0);
  const std::string table = r.Table();
  EXPECT_NE(table.find("30-50        0.50 no ground truth        0        1        0\n"),
            std::string::npos)
      << table;
  EXPECT_NE(table.find("50+          0.50 no ground truth        0        0        0\n"),
            std::string::npos)
      << table;
  EXPECT_NE(r.Csv().find("\n30-50,0.5,,0,1,0,global\n"), std::string::npos) << r.Csv();
  EXPECT_NE(r.Json().find("\"bucket\": \"50+\",\n   \"iou\": 0.5,\n   \"ap\": null,"),
            std::string::npos)
      << r.Json();
  // Every box invisible (dropped): no "all" AP either, and no interval.
  const GtBox hidden{Box(10, 0, 4, 2), false, {}};
  const std::vector<EvalFrame> none{Frame("1:0", {{hidden.box, 0.9}}, {hidden}),
                                    Frame("2:0", {}, {hidden})};
  EXPECT_EQ(Evaluate(none).Ap(0.5), std::nullopt);
  const ApInterval interval = BootstrapAp(none, 0.5);
  EXPECT_EQ(interval.value, std::nullopt);
  EXPECT_EQ(BootstrapTable({0.5}, {interval}, false), "AP@0.5 no ground truth (2 episodes)\n");
  EXPECT_EQ(BootstrapTable({0.5}, {BootstrapAp(none, 0.5, {}, &none)}, true),
            "AP@0.5 minus baseline, 95 % interval: no ground truth (2 episodes): untested (no "
            "ground truth)\n");
}

// Regression: a resample of episodes without ground truth scored AP 0 and pulled the interval
// down; such a resample has no AP and is left out.
TEST(BootstrapAp, ResamplesWithoutGroundTruthAreLeftOut) {
  const GtBox g{Box(10, 0, 4, 2), true, {}};
  std::vector<EvalFrame> frames;
  for (const char* episode : {"1", "2"}) {
    for (int tick = 0; tick < 3; ++tick) {
      const std::string id = std::string(episode) + ":" + std::to_string(tick);
      const bool truth = std::string(episode) == "1";
      frames.push_back(
          Frame(id, truth ? std::vector<ScoredBox>{{g.box, 0.9}} : std::vector<ScoredBox>{},
                truth ? std::vector<GtBox>{g} : std::vector<GtBox>{}));
    }
  }
  // Episode 1 is found perfectly, episode 2 has nothing to find: every defined resample has AP 1.
  EXPECT_EQ(BootstrapTable({0.5}, {BootstrapAp(frames, 0.5)}, false),
            "AP@0.5 1.000  95 % interval [1.000, 1.000] (2 episodes)\n");
}

// A bucket's interval scores that bucket only: two cars per frame, one the ego sees (12 points)
// and one only its partners see (0). The method finds both in episode "1" and only the seen one
// in "2"; the baseline finds the seen one always. On ego:0 the method leads by recall 1/2 (AP
// 0.5 against none found); on ego:10+ the two tie exactly.
TEST(BootstrapAp, ABucketScoresItsGroundTruthOnly) {
  std::vector<EvalFrame> method, baseline;
  for (const char* episode : {"1", "2"}) {
    for (int tick = 0; tick < 3; ++tick) {
      const std::string id = std::string(episode) + ":" + std::to_string(tick);
      const std::vector<GtBox> gt{{Box(10, 0, 4, 2), true, "car", 12},
                                  {Box(30, 0, 4, 2), true, "car", 0}};
      std::vector<ScoredBox> found{{Box(10, 0, 4, 2), 0.9}};
      baseline.push_back(Frame(id, found, gt));
      if (std::string(episode) == "1") found.push_back({Box(30, 0, 4, 2), 0.8});
      method.push_back(Frame(id, found, gt));
    }
  }
  const ApInterval hidden = BootstrapAp(method, 0.5, "ego:0", {}, &baseline);
  EXPECT_NEAR(hidden.value.value(), 0.5, 1e-12);
  EXPECT_NEAR(hidden.low, 0.0, 1e-12);  // a resample of episode 2 twice: both find none
  EXPECT_NEAR(hidden.high, 1.0, 1e-12);
  const ApInterval seen = BootstrapAp(method, 0.5, "ego:10+", {}, &baseline);
  EXPECT_EQ(seen.value, 0.0);
  EXPECT_EQ(seen.high, 0.0);
  EXPECT_EQ(BootstrapAp(method, 0.5, "all").value, BootstrapAp(method, 0.5).value);
  EXPECT_NEAR(BootstrapAp(method, 0.5, "0-30").value.value(), 1.0, 1e-12);
  EXPECT_EQ(ErrorText([&] { BootstrapAp(method, 0.5, "ego:3"); }),
            "bootstrap: no bucket 'ego:3' (expected all | 0-30 | 30-50 | 50+ | ego:0 | ego:1-9 | "
            "ego:10+)");
}

// `codiff eval --baseline`'s lines print differences as the study tables do.
TEST(BootstrapTable, DifferenceLinesUseFormatDifference) {
  EXPECT_EQ(BootstrapTable({0.5, 0.7},
                           {{-0.00032, -0.00041, -0.00012, 3}, {0.0124, -0.0041, 0.0203, 3}}, true),
            "AP@0.5 minus baseline, 95 % interval: -0.0003 [-0.0004, -0.0001] (3 episodes): worse\n"
            "AP@0.7 minus baseline, 95 % interval: +0.012 [-0.004, +0.020] (3 episodes): tie\n");
}

// One episode resamples to itself: its "interval" [x, x] decides nothing and is not printed
// as if it did (a probe read "+0.100 [+0.100, +0.100] (1 episodes): better").
TEST(BootstrapTable, OneEpisodeGivesNoIntervalAndNoVerdict) {
  const ApInterval one{0.1, 0.1, 0.1, 1};
  EXPECT_STREQ(DifferenceVerdict(one), "untested (an interval needs >= 2 episodes)");
  EXPECT_EQ(FormatDifference(one), "+0.100 [no interval]");
  EXPECT_EQ(BootstrapTable({0.5}, {one}, true),
            "AP@0.5 minus baseline, 95 % interval: +0.100 [no interval] (1 episodes): untested (an "
            "interval needs >= 2 episodes)\n");
  EXPECT_EQ(BootstrapTable({0.5}, {{0.7, 0.7, 0.7, 1}}, false),
            "AP@0.5 0.700  (1 episode: an interval needs >= 2 episodes)\n");
}

TEST(VocAllPointAp, InterpolatesTheEnvelope) {
  // Precision dips then recovers: the envelope takes the later maximum.
  EXPECT_DOUBLE_EQ(VocAllPointAp({0.25, 0.25, 0.5, 0.75}, {1.0, 0.5, 0.67, 0.75}),
                   0.25 * 1.0 + 0.25 * 0.75 + 0.25 * 0.75);
}

TEST(ReadEvalFiles, FormatAndErrors) {
  const std::string dir = testing::TempDir();
  std::ofstream(dir + "/gt.json")
      << R"({"frames": [{"id": "s/000001", "boxes": [{"center": [10, 0, -1], "size": [4, 2, 1.5], "yaw": 0}]},
                        {"id": "s/000002", "boxes": []}]})";
  std::ofstream(dir + "/det.json")
      << R"({"frames": [{"id": "s/000001", "boxes": [{"center": [10, 0, -1], "size": [4, 2, 1.5], "yaw": 0, "score": 0.8}]}]})";
  const std::vector<EvalFrame> frames = ReadEvalFiles(dir + "/det.json", dir + "/gt.json");
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_DOUBLE_EQ(Evaluate(frames).Ap(0.7).value(), 1.0);
  std::ofstream(dir + "/bad.json") << R"({"frames": [{"id": "s/9", "boxes": []}]})";
  try {
    ReadEvalFiles(dir + "/bad.json", dir + "/gt.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), dir + "/bad.json: frame 's/9' is not in " + dir + "/gt.json");
  }
  std::ofstream(dir + "/neg.json")
      << R"({"frames": [{"id": "s/000001", "boxes": [{"center": [0, 0, 0], "size": [-4, 2, 1], "yaw": 0, "score": 1}]}]})";
  EXPECT_THROW(ReadEvalFiles(dir + "/neg.json", dir + "/gt.json"), Error);
  // The ego's own points (optional) feed the occlusion buckets; a negative count is refused.
  std::ofstream(dir + "/gt_points.json")
      << R"({"frames": [{"id": "s/000001", "boxes": [{"center": [10, 0, -1], "size": [4, 2, 1.5], "yaw": 0, "ego_points": 0}]}]})";
  EXPECT_DOUBLE_EQ(
      Evaluate(ReadEvalFiles(dir + "/det.json", dir + "/gt_points.json")).Ap(0.7, "ego:0").value(),
      1.0);
  std::ofstream(dir + "/gt_negative.json")
      << R"({"frames": [{"id": "s/000001", "boxes": [{"center": [10, 0, -1], "size": [4, 2, 1.5], "yaw": 0, "ego_points": -3}]}]})";
  try {
    ReadEvalFiles(dir + "/det.json", dir + "/gt_negative.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'ego_points' must be a whole number"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace codiff::pipeline
