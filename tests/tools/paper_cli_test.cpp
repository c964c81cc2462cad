// `codiff paper --quick` (label "paper", a few minutes): every table of the study is written,
// with the plot and the JSON; run again it recomputes nothing and writes the same JSON.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"

namespace codiff {
namespace {

namespace fs = std::filesystem;

// --seeds and --frames over a study are checked with its file before any job runs, and
// --studies takes the studies' ids in the order paper.md prints them.
TEST(CodiffPaper, FlagsOverAStudyAreCheckedBeforeAnyJob) {
  const std::string out = testing_cli::TempIn("codiff_paper_cli_test", "flags");
  fs::remove_all(out);
  ProcessResult r = RunProcess({testing_cli::Codiff(), "paper", "--quick", "--out", out,
                                "--studies", "main", "--seeds", "1,1"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: paper study main: field 'seeds': 1 is listed twice\n");
  r = RunProcess({testing_cli::Codiff(), "paper", "--out", out, "--studies", "bogus"});
  EXPECT_NE(r.exit_code, 0);
  EXPECT_EQ(r.output,
            "codiff: error: --studies: expected main | delay | link | extreme | similarity | tau2 "
            "| sampler | condition | rate | attackers, got 'bogus'\n");
  EXPECT_FALSE(fs::exists(out + "/main"));
}

TEST(CodiffPaper, QuickWritesEveryTableAndResumes) {
  const std::string out = testing_cli::TempIn("codiff_paper_cli_test", "quick");
  fs::remove_all(out);
  const ProcessResult r = RunProcess({testing_cli::Codiff(), "paper", "--quick", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string md = ReadFileOrThrow(out + "/paper.md");
  for (const char* heading :
       {"## (a) Main table", "## (c) PCM × TCM", "## Relative-pose error", "## (i) Cost",
        "## (b) AP@0.5 / AP@0.7 against delay", "## (j) Extreme noise", "− ego-only at σ 0.8",
        "![AP@0.5 against delay]", "## (d) PCM's graph similarity",
        "## (e) PCM's candidate distance", "## (g) codiff's sampler × steps",
        "## (f) codiff's condition", "## (h) codiff's compression rate",
        "## (k) Every method under each", "## AP@0.5 / AP@0.7 by distance from the ego",
        "## AP@0.5 / AP@0.7 against the link's bandwidth"}) {
    EXPECT_NE(md.find(heading), std::string::npos) << heading;
  }
  for (const char* cell : {"| codiff + pcm |", "| late-mc + pcm |", "| none (ego only) |",
                           "| nearest |", "| no matching (aligner none) |", "| tau2_3 |",
                           "| ddim_k4 |", "| tau64 |", "| ghost5 |", "| unlimited | 100Mbps |"}) {
    EXPECT_NE(md.find(cell), std::string::npos) << cell;
  }
  EXPECT_TRUE(fs::is_regular_file(out + "/delay.png"));
  EXPECT_TRUE(fs::is_regular_file(out + "/link_intersection.png"));
  const std::string json = ReadFileOrThrow(out + "/paper.json");
  const nlohmann::json j = nlohmann::json::parse(json);
  EXPECT_EQ(j["ablation"].size(), 4u);
  // (c): a TCM row also minus the same aligner without the TCM, which on the point estimate is
  // its difference against neither less codiff-base's (every difference pairs the same frames).
  for (const char* aligner : {"pcm", "none"}) {
    const nlohmann::json *tcm = nullptr, *base = nullptr;
    for (const nlohmann::json& row : j["ablation"]) {
      if (row["cell"] == std::string("codiff/") + aligner) tcm = &row;
      if (row["cell"] == std::string("codiff-base/") + aligner) base = &row;
    }
    ASSERT_TRUE(tcm != nullptr && base != nullptr) << aligner;
    EXPECT_FALSE(base->contains("ap50_minus_without_tcm"));
    ASSERT_TRUE(tcm->contains("ap50_minus_without_tcm") && tcm->contains("ap70_minus_without_tcm"));
    for (const char* iou : {"ap50", "ap70"}) {
      const double via_neither = (*tcm)[std::string(iou) + "_minus_neither"][0].get<double>() -
                                 (*base)[std::string(iou) + "_minus_neither"][0].get<double>();
      EXPECT_NEAR((*tcm)[std::string(iou) + "_minus_without_tcm"][0].get<double>(), via_neither,
                  1e-12)
          << aligner << " " << iou;
    }
  }
  EXPECT_FALSE(j["main"].empty());
  EXPECT_FALSE(j["delay"].empty());
  EXPECT_FALSE(j["extreme"].empty());
  // (j): every fusion cell minus ego-only at the last noise level, paired over the 2 seeds.
  for (const nlohmann::json& row : j["extreme"]) {
    SCOPED_TRACE(row.dump());
    if (row["method"] == "none") {
      EXPECT_FALSE(row.contains("ap50_minus_ego_only"));
      continue;
    }
    ASSERT_TRUE(row.contains("ap50_minus_ego_only"));
    EXPECT_EQ(row["ap50_minus_ego_only"].size(), 3u);
    EXPECT_LE(row["ap70_minus_ego_only"][1].get<double>(),
              row["ap70_minus_ego_only"][2].get<double>());
  }
  // (d): late's and codiff's rows, uncalibrated and per variant; (e), (g): one method's rows
  // per variant (two methods for (g)); (k): a row per method.
  EXPECT_EQ(j["similarity"].size(), 2u * 3u);
  EXPECT_EQ(j["tau2"].size(), 2u);
  EXPECT_EQ(j["sampler"].size(), 2u * 2u);
  EXPECT_EQ(j["attackers"].size(), 4u);
  EXPECT_EQ(j["condition"].size(), 2u * 2u);  // (f), (h): two methods per variant
  EXPECT_EQ(j["rate"].size(), 2u * 2u);
  // Each variant's job ran on the variant's own TCM weights (its settings, not the sweep's text).
  const nlohmann::json none_job = nlohmann::json::parse(
      ReadFileOrThrow(out + "/condition/jobs/intersection_none_d100_s21.json"));
  std::string codiff_weights;
  for (const nlohmann::json& setting : none_job.at("settings")) {
    if (setting.at(0) == "fusion_weights.codiff") codiff_weights = setting.at(1);
  }
  EXPECT_NE(codiff_weights.find("models/ablations/tcm_none_tau32.pt"), std::string::npos)
      << codiff_weights;
  EXPECT_FALSE(j["main_by_distance"].empty());
  EXPECT_FALSE(j["main_by_occlusion"].empty());
  EXPECT_EQ(j["attackers_by_distance"].size(), 4u);
  // The link study: a row per method with a cell per bandwidth; late's boxes (~0.01 Mbit) take
  // 0.1 ms on a 100 Mbit/s link, so they still arrive after the delay's one frame.
  ASSERT_EQ(j["link"].size(), 3u);
  const nlohmann::json& late = j["link"][1];
  EXPECT_EQ(late["method"], "late");
  ASSERT_EQ(late["cells"].size(), 2u);
  EXPECT_EQ(late["cells"][1]["link_mbps"], 100);
  EXPECT_EQ(late["cells"][1]["age_ms"], 100.0);
  EXPECT_EQ(late["cells"][1]["ap50"], late["cells"][0]["ap50"]);
  for (const char* study : {"main", "delay", "extreme", "similarity", "tau2", "sampler",
                            "condition", "rate", "attackers", "link"}) {
    EXPECT_TRUE(fs::is_regular_file(out + "/" + study + "/sweep.csv")) << study;
  }
  // Resumed: every job file is reused, and the numbers are the same.
  const ProcessResult again = RunProcess({testing_cli::Codiff(), "paper", "--quick", "--out", out});
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("2 resumed"), std::string::npos) << again.output;
  EXPECT_EQ(ReadFileOrThrow(out + "/paper.json"), json);
}

}  // namespace
}  // namespace codiff
