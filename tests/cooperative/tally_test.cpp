// CooperativeTally: JSON reads back to the same tally; pooling episodes appends frames and sums
// counts; pooled tallies give the report one tally over all episodes gives; what cannot pool
// (an episode twice, other cells, unnamed episodes, malformed JSON) is refused by name.
#include "pipeline/cooperative/tally.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "pipeline/cooperative/runner.h"
#include "sim/base/error.h"

namespace codiff::pipeline {
namespace {

Box3d MakeBox(double x, double y, double yaw) {
  Box3d b;
  b.center = {x, y, -1.0 / 3.0};
  b.size = {4.5, 1.9, 1.6};
  b.yaw = yaw;
  return b;
}

const CellKey kEgoOnly{"none", std::nullopt, 0};
const CellKey kLate{"late", calib::AlignerKind::kPcm, 0};

// One episode of `ticks` frames and two cells; detections drift with `offset`, so cells differ.
CooperativeTally Episode(const std::string& name, int ticks, double offset) {
  CooperativeTally t;
  t.episodes.insert(name);
  t.frames = ticks;
  t.noise_levels = {0.4};
  for (const char* method : {"none", "late"}) {
    const CellKey key = std::string(method) == "none" ? kEgoOnly : kLate;
    for (int k = 0; k < ticks; ++k) {
      EvalFrame f;
      f.id = name + ":" + std::to_string(10 * k);
      for (int i = 0; i < 3; ++i) {
        const Box3d truth = MakeBox(10.0 * i + 0.1 * k, 2.0 * i, 0.3 * i);
        f.ground_truth.push_back({truth, i != 2, "car", 7 * i});
        Box3d found = truth;
        found.center.x() += offset * (i + 1) + (std::string(method) == "late" ? 0.7 : 0.0);
        f.detections.push_back({found, 0.9 - 0.1 * i + 1e-3 * k});
      }
      t.cells[key].frames.push_back(f);
    }
    t.cells[key].cost = {12.5 * ticks, 8e5 * ticks, ticks, 2 * ticks, 200.0 * ticks};
  }
  PoseErrors& e = t.cells[kLate].pose_errors;
  e.before_m = {0.5 + offset, 0.7}, e.after_m = {0.1, 0.2 + offset};
  e.before_deg = {0.4, 1.0 / 3.0}, e.after_deg = {0.1, 0.05};
  e.fallbacks = 1, e.senders = 2, e.milliseconds = 3.25, e.calls = 2;
  e.reasons["too_few_matches"] = 1;
  DefenceStats& d = t.cells[kLate].defence;
  d.honest = 4, d.honest_rejected = 1, d.honest_reasons["stale stamp"] = 1;
  d.honest_refuted = {0.0, 0.25};
  return t;
}

void ExpectSameReport(const CooperativeReport& a, const CooperativeReport& b) {
  ASSERT_EQ(a.rows.size(), b.rows.size());
  for (std::size_t i = 0; i < a.rows.size(); ++i) {
    EXPECT_EQ(a.rows[i].method, b.rows[i].method);
    EXPECT_EQ(a.rows[i].ap50, b.rows[i].ap50);
    EXPECT_EQ(a.rows[i].ap70, b.rows[i].ap70);
    EXPECT_EQ(a.rows[i].ap50_interval.low, b.rows[i].ap50_interval.low);
    EXPECT_EQ(a.rows[i].median_after_m, b.rows[i].median_after_m);
    EXPECT_EQ(a.rows[i].fuse_ms, b.rows[i].fuse_ms);
  }
  EXPECT_EQ(a.Json(), b.Json());
}

TEST(CooperativeTally, JsonReadsBackExactly) {
  const CooperativeTally t = Episode("21", 4, 0.123456789012345);
  const CooperativeTally back = ReadTallyJson(TallyJson(t), "t.json");
  EXPECT_EQ(TallyJson(back), TallyJson(t));
  EXPECT_EQ(back.episodes, t.episodes);
  EXPECT_EQ(back.frames, 4);
  const EvalFrame& f = back.cells.at(kLate).frames[3];
  const EvalFrame& g = t.cells.at(kLate).frames[3];
  EXPECT_EQ(f.id, g.id);
  EXPECT_EQ(f.detections[1].box.center.x(), g.detections[1].box.center.x());  // bit-exact
  EXPECT_EQ(f.ground_truth[2].visible, false);
  EXPECT_EQ(f.ground_truth[2].ego_points, 14);
  EXPECT_EQ(back.cells.at(kLate).pose_errors.before_deg[1], 1.0 / 3.0);
  EXPECT_EQ(back.cells.at(kLate).defence.honest_reasons.at("stale stamp"), 1);
  EXPECT_EQ(back.Find("late", calib::AlignerKind::kPcm, 0.4), &back.cells.at(kLate));
}

TEST(CooperativeTally, PooledEpisodesGiveTheReportOfOneTallyOverAll) {
  const CooperativeTally a = Episode("21", 5, 0.1), b = Episode("22", 3, 0.6);
  CooperativeTally pooled;
  pooled.Merge(ReadTallyJson(TallyJson(a), "a.json"), "a.json");
  pooled.Merge(ReadTallyJson(TallyJson(b), "b.json"), "b.json");
  EXPECT_EQ(pooled.frames, 8);
  EXPECT_EQ(pooled.cells.at(kEgoOnly).frames.size(), 8u);
  EXPECT_EQ(pooled.cells.at(kLate).cost.messages, 16);
  EXPECT_EQ(pooled.cells.at(kLate).cost.age_ms, 1600.0);  // 100 ms per message
  EXPECT_EQ(pooled.cells.at(kLate).pose_errors.before_m.size(), 4u);
  EXPECT_EQ(pooled.cells.at(kLate).defence.honest_rejected, 2);
  // The same tally built by hand, as one run over both episodes accumulates it.
  CooperativeTally direct = a;
  direct.episodes.insert("22");
  direct.frames += b.frames;
  for (const auto& [key, cell] : b.cells) {
    std::vector<EvalFrame>& frames = direct.cells[key].frames;
    frames.insert(frames.end(), cell.frames.begin(), cell.frames.end());
    CellCost& cost = direct.cells[key].cost;
    cost.milliseconds += cell.cost.milliseconds, cost.bits += cell.cost.bits;
    cost.frames += cell.cost.frames, cost.messages += cell.cost.messages;
    cost.age_ms += cell.cost.age_ms;
  }
  PoseErrors& e = direct.cells[kLate].pose_errors;
  const PoseErrors& eb = b.cells.at(kLate).pose_errors;
  for (auto [to, from] : {std::pair{&e.before_m, &eb.before_m},
                          {&e.after_m, &eb.after_m},
                          {&e.before_deg, &eb.before_deg},
                          {&e.after_deg, &eb.after_deg}}) {
    to->insert(to->end(), from->begin(), from->end());
  }
  e.fallbacks += eb.fallbacks, e.senders += eb.senders, e.calls += eb.calls;
  e.milliseconds += eb.milliseconds, e.reasons["too_few_matches"] += 1;
  DefenceStats& d = direct.cells[kLate].defence;
  d.honest += 4, d.honest_rejected += 1, d.honest_reasons["stale stamp"] += 1;
  d.honest_refuted.insert(d.honest_refuted.end(), {0.0, 0.25});
  EvalOptions options;
  options.range = BevRange{-50, -50, 50, 50};
  const CooperativeReport merged = MakeCooperativeReport(pooled, options, "s", {{"k", "v"}});
  ExpectSameReport(merged, MakeCooperativeReport(direct, options, "s", {{"k", "v"}}));
  EXPECT_EQ(merged.episodes, 2);
  EXPECT_FALSE(merged.comparisons.empty());             // two episodes: intervals and differences
  EXPECT_LT(merged.rows[1].ap70, merged.rows[0].ap70);  // late is offset by 0.7 m
  // Each episode's AP is its own run's: the pooled report keeps the seeds apart.
  for (const CooperativeRow& row : merged.rows) {
    ASSERT_EQ(row.by_episode.size(), 2u);
    for (int k = 0; k < 2; ++k) {
      const CooperativeTally& alone = k == 0 ? a : b;
      const EvalResult own = Evaluate(alone.cells.at(row.cell).frames, options);
      EXPECT_EQ(row.by_episode[k].episode, k == 0 ? "21" : "22");
      EXPECT_EQ(row.by_episode[k].ap50, own.Ap(0.5));
      EXPECT_EQ(row.by_episode[k].ap70, own.Ap(0.7));
      EXPECT_EQ(row.by_episode[k].partner_ap50, own.Ap(0.5, "ego:0"));
      EXPECT_EQ(row.by_episode[k].ground_truth, own.rows[0].ground_truth);
    }
  }
  // The differences on what only partners see (the first box of each frame: 0 ego points).
  ASSERT_TRUE(merged.comparisons[0].partner_ap50.value.has_value());
  EXPECT_EQ(merged.comparisons[0].partner_ap50.value,
            BootstrapAp(pooled.cells.at(kLate).frames, 0.5, "ego:0", options,
                        &pooled.cells.at(kEgoOnly).frames)
                .value);
  // Standings: ego-only leads at AP@0.7 and is compared with the runner-up, late with it.
  ASSERT_EQ(merged.standings.size(), 2u);
  EXPECT_TRUE(merged.standings[0].leads70);
  EXPECT_EQ(merged.standings[0].rival70, "late/pcm @ 0.4");
  EXPECT_GT(merged.standings[0].ap70.value.value(), 0);
  EXPECT_FALSE(merged.standings[1].leads70);
  EXPECT_EQ(merged.standings[1].rival70, "none/- @ 0.4");
  EXPECT_DOUBLE_EQ(merged.standings[1].ap70.value.value(),
                   merged.rows[1].ap70.value() - merged.rows[0].ap70.value());
  EXPECT_STREQ(StandingVerdict(true, {0.1, 0.02, 0.2, 2}), "first");
  EXPECT_STREQ(StandingVerdict(true, {0.1, -0.02, 0.2, 2}), "tied first");
  EXPECT_STREQ(StandingVerdict(false, {-0.1, -0.2, 0.01, 2}), "tied first");
  EXPECT_STREQ(StandingVerdict(false, {-0.1, -0.2, -0.01, 2}), "behind");
}

// Regression: a bucket or a cell without ground truth (Episode's boxes all lie within 30 m and
// none of its visible ones has 10+ ego points; a range away from them holds none) printed AP
// 0.0000 and wrote 0. It says "no ground truth" and writes null.
TEST(CooperativeReport, CellsAndBucketsWithoutGroundTruthHaveNoAp) {
  CooperativeTally pooled;
  pooled.Merge(Episode("21", 3, 0.1), "a.json");
  pooled.Merge(Episode("22", 3, 0.2), "b.json");
  EvalOptions options;
  options.range = BevRange{-50, -50, 50, 50};
  const CooperativeReport buckets = MakeCooperativeReport(pooled, options, "s", {});
  const std::string table = buckets.Table();
  EXPECT_NE(table.find("0-30 (12)       30-50 (0)         50+ (0)"), std::string::npos) << table;
  EXPECT_NE(table.find(" no ground truth no ground truth "), std::string::npos) << table;
  const nlohmann::json json = nlohmann::json::parse(buckets.Json());
  for (const nlohmann::json& row : json["rows"]) {
    for (const char* of : {"by_distance", "by_occlusion"}) {
      for (const nlohmann::json& b : row[of]) {
        EXPECT_EQ(b["ap"].is_null(), b["ground_truth"] == 0) << b.dump();
      }
    }
  }
  options.range = BevRange{100, 100, 150, 150};
  const CooperativeReport empty = MakeCooperativeReport(pooled, options, "s", {});
  ASSERT_EQ(empty.rows.size(), 2u);
  EXPECT_EQ(empty.rows[1].ap50, std::nullopt);
  EXPECT_EQ(empty.rows[1].ap50_interval.value, std::nullopt);
  const std::string empty_table = empty.Table();
  EXPECT_NE(empty_table.find("late    pcm        0.40 no ground truth              0  "),
            std::string::npos)
      << empty_table;
  EXPECT_NE(empty_table.find("  late    pcm       0.40  AP@0.5 no ground truth  AP@0.7 no ground "
                             "truth\n"),
            std::string::npos)
      << empty_table;
  EXPECT_NE(empty_table.find("none/- @ 0.4       AP@0.5 no ground truth         untested (no "
                             "ground truth)"),
            std::string::npos)
      << empty_table;
  EXPECT_EQ(empty_table.find("0.000"), std::string::npos) << empty_table;
  const nlohmann::json empty_json = nlohmann::json::parse(empty.Json());
  for (const nlohmann::json& row : empty_json["rows"]) {
    for (const char* key : {"ap30", "ap50", "ap70"}) EXPECT_TRUE(row[key].is_null()) << row.dump();
    EXPECT_TRUE(row["ap50_interval"]["value"].is_null()) << row.dump();
  }
  for (const nlohmann::json& c : empty_json["comparisons"]) {
    EXPECT_TRUE(c["ap50_difference"]["value"].is_null()) << c.dump();
  }
}

TEST(CooperativeTally, RefusesWhatCannotPool) {
  CooperativeTally pooled;
  pooled.Merge(Episode("21", 2, 0.0), "a.json");
  const auto message = [&](const CooperativeTally& t) {
    try {
      CooperativeTally copy = pooled;
      copy.Merge(t, "b.json");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message(Episode("21", 2, 0.0)).find("b.json: episode '21' is pooled twice"),
            std::string::npos);
  CooperativeTally other = Episode("22", 2, 0.0);
  other.cells.erase(kLate);
  EXPECT_NE(message(other).find("other cells"), std::string::npos);
  CooperativeTally unnamed = Episode("23", 2, 0.0);
  unnamed.episodes.clear();
  EXPECT_NE(message(unnamed).find("named episodes"), std::string::npos);
  for (const char* text : {"", "{}", "[1]", R"({"frames": 1, "episodes": ["1"], "cells": [{}]})",
                           R"({"frames": "x", "episodes": [], "cells": [], "levels": []})"}) {
    try {
      ReadTallyJson(text, "job.json");
      ADD_FAILURE() << "accepted: " << text;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("job.json: not a cooperative tally"), std::string::npos)
          << e.what();
    }
  }
}

}  // namespace
}  // namespace codiff::pipeline
