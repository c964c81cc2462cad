// Sweeps: the file is read strictly and every axis checked before a job runs; jobs expand in a
// fixed order and every job goes to exactly one rank for K = 1..5; job files tell their sweep
// (resume refuses another sweep's); the merge pools each (scenario, delay) over the seeds that
// finished and lists the failed and missing jobs.
#include "pipeline/run/sweep.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "sim/base/error.h"
#include "sim/base/files.h"
#include "tests/error_text.h"

namespace codiff::pipeline {
namespace {

namespace fs = std::filesystem;

const std::string kScenarios = std::string(CODIFF_SOURCE_DIR) + "/scenarios/";

std::string SweepText(const std::string& extra = "") {
  return "scenarios: [" + kScenarios + "intersection.yaml, " + kScenarios +
         "urban_grid.yaml]\nseeds: [21, 22, 23]\nnoise: [0.0, 0.4]\ndelays_ms: [0, 100]\n"
         "methods: [none, late]\naligners: [pcm]\nframes: 20\n" +
         extra;
}

std::string ErrorOf(const std::string& text) {
  return ErrorText([&] { ReadSweepConfig(text, "s.yaml"); }, "accepted");
}

TEST(Sweep, ExpandsScenarioMajorThenDelayThenSeed) {
  const std::vector<SweepJob> jobs = ExpandJobs(ReadSweepConfig(SweepText(), "s.yaml"));
  ASSERT_EQ(jobs.size(), 2u * 2u * 3u);
  EXPECT_EQ(jobs[0].name, "intersection_d0_s21");
  EXPECT_EQ(jobs[2].name, "intersection_d0_s23");
  EXPECT_EQ(jobs[3].name, "intersection_d100_s21");
  EXPECT_EQ(jobs[11].name, "urban_grid_d100_s23");
  for (std::size_t i = 0; i < jobs.size(); ++i) EXPECT_EQ(jobs[i].index, static_cast<int>(i));
}

TEST(Sweep, VariantsComeBetweenScenarioAndDelay) {
  const std::vector<SweepJob> jobs = ExpandJobs(ReadSweepConfig(
      SweepText("variants:\n  - {name: tau2_3, tau2: 3}\n"
                "  - {name: ghost, attackers: [{agents: [1], kind: ghost, count: 5}]}\n"),
      "s.yaml"));
  ASSERT_EQ(jobs.size(), 2u * 2u * 2u * 3u);
  EXPECT_EQ(jobs[0].name, "intersection_tau2_3_d0_s21");
  EXPECT_EQ(jobs[0].variant, 0);
  EXPECT_EQ(jobs[6].name, "intersection_ghost_d0_s21");
  EXPECT_EQ(jobs[6].variant_name, "ghost");
  EXPECT_EQ(jobs[23].name, "urban_grid_ghost_d100_s23");
  // Without variants a job has none, and its name is as it always was.
  EXPECT_EQ(ExpandJobs(ReadSweepConfig(SweepText(), "s.yaml"))[0].variant, -1);
}

TEST(Sweep, RefusesABadVariantBeforeAnyJob) {
  const auto has = [](const std::string& error, const std::string& part) {
    EXPECT_NE(error.find(part), std::string::npos) << error;
  };
  const auto with = [](const std::string& variants) { return SweepText("variants:\n" + variants); };
  has(ErrorOf(with("  - {tau2: 3}\n")), "name");
  has(ErrorOf(with("  - {name: a/b}\n")), "field 'variants[0].name'");
  has(ErrorOf(with("  - {name: a}\n  - {name: a}\n")), "'variants[1].name': 'a' is listed twice");
  has(ErrorOf(with("  - {name: a, colour: red}\n")), "colour");
  has(ErrorOf(with("  - {name: a, tau2: -2}\n")), "'variants[0]': calibration field 'tau2'");
  has(ErrorOf(with("  - {name: a, similarity: magic}\n")), "similarity");
  has(ErrorOf(with("  - {name: a, min_matches: 0}\n")),
      "'variants[0]': calibration field 'min_matches' must be >= 1");
  has(ErrorOf(with("  - {name: a, tcm_sampler: euler}\n")), "variants[0].tcm_sampler");
  has(ErrorOf(with("  - {name: a, tcm_steps: 0}\n")), "variants[0].tcm_steps");
  has(ErrorOf(with("  - {name: a, tcm_steps: 5, tcm_start: 3}\n")), "1 .. tcm_start + 1 = 4");
  has(ErrorOf(with("  - {name: a, feature_frame: world}\n")),
      "s.yaml:9: 'variants[0].feature_frame': expected ego | sender, got 'world'");
  has(ErrorOf(with("  - {name: a, link_mbps: -5}\n")), "variants[0].link_mbps': expected a finite");
  has(ErrorOf(with("  - {name: a, fusion_weights: {late: a.pt}}\n")),
      "'variants[0].fusion_weights.late': not a feature method");
  has(ErrorOf(with("  - {name: a, fusion_weights: {codiff: /no/such/tcm.pt}}\n")),
      "'variants[0].fusion_weights.codiff': no file '/no/such/tcm.pt'");
  // codiff's sampling set for a sweep without codiff.
  has(ErrorOf(with("  - {name: a, tcm_steps: 4}\n")),
      "s.yaml: field 'variants[0].tcm_steps': read by codiff and codiff-latent only, and "
      "'variants[0].methods' has neither");
  // A calibration setting no aligner of the sweep reads: tau2 and min_matches are PCM's and RoCo's,
  // tau1 and the similarity PCM's alone.
  const auto aligned_by = [](const std::string& aligners, const std::string& variant) {
    std::string text = SweepText("variants:\n" + variant);
    text.replace(text.find("aligners: [pcm]"), 15, "aligners: [" + aligners + "]");
    return ErrorOf(text);
  };
  has(aligned_by("none", "  - {name: a, min_matches: 4}\n"),
      "s.yaml: field 'variants[0].min_matches': read by pcm and roco only, and "
      "'variants[0].aligners' has neither");
  EXPECT_EQ(aligned_by("none, roco", "  - {name: a, min_matches: 4, tau2: 3}\n"), "accepted");
  has(aligned_by("roco", "  - {name: a, similarity: edge}\n"),
      "s.yaml: field 'variants[0].similarity': read by pcm only, and 'variants[0].aligners' has "
      "no pcm");
  // An attacker on an agent the scenario does not have.
  has(ErrorOf(with("  - {name: a, attackers: [{agents: [42], kind: ghost}]}\n")),
      "variants[0].attackers' on scenario intersection");
  has(ErrorOf(with("  - {name: a, attackers: [{agents: [1], kind: teleport}]}\n")), "teleport");
}

// The paper's studies are sweep files (scenarios/paper/, quick/): each reads and checks as a sweep
// with its paths taken from the checkout's root, as `codiff sweep` run there takes them.
TEST(Sweep, ThePapersStudiesAreSweepFilesThatCheck) {
  const std::string root = CODIFF_SOURCE_DIR;
  int studies = 0;
  for (const char* folder : {"/scenarios/paper", "/scenarios/paper/quick"}) {
    for (const auto& entry : fs::directory_iterator(root + folder)) {
      if (entry.path().extension() != ".yaml") continue;
      const std::string file = entry.path().string();
      const SweepConfig sweep = ReadSweepConfig(
          ReadFileOrThrow(file), file, [&root](const std::string& p) { return root + "/" + p; });
      EXPECT_FALSE(ExpandJobs(sweep).empty()) << file;
      ++studies;
    }
  }
  EXPECT_EQ(studies, 20);
}

TEST(Sweep, EveryJobRunsOnExactlyOneRank) {
  const std::vector<SweepJob> jobs = ExpandJobs(ReadSweepConfig(SweepText(), "s.yaml"));
  for (int ranks = 1; ranks <= 5; ++ranks) {
    std::multiset<int> seen;
    for (int r = 0; r < ranks; ++r) {
      for (const SweepJob& job : JobsOfRank(jobs, r, ranks)) {
        EXPECT_EQ(job.index % ranks, r);
        seen.insert(job.index);
      }
    }
    ASSERT_EQ(seen.size(), jobs.size()) << ranks << " ranks";
    for (std::size_t i = 0; i < jobs.size(); ++i) EXPECT_EQ(seen.count(static_cast<int>(i)), 1u);
  }
  EXPECT_THROW(JobsOfRank(jobs, 2, 2), Error);
  EXPECT_THROW(JobsOfRank(jobs, 0, 0), Error);
}

TEST(Sweep, RefusesABadFileBeforeAnyJob) {
  const auto has = [](const std::string& error, const std::string& part) {
    EXPECT_NE(error.find(part), std::string::npos) << error;
  };
  has(ErrorOf(SweepText("colour: red\n")), "colour");
  has(ErrorOf("scenarios: []\nseeds: [1]\n"), "s.yaml: field 'scenarios': expected a non-empty");
  has(ErrorOf(SweepText() + "aligners: []\n"), "aligners");  // a repeated key
  has(ErrorOf("scenarios: [" + kScenarios + "intersection.yaml]\nseeds: []\n"),
      "field 'seeds': expected a non-empty list");
  has(ErrorOf("scenarios: [" + kScenarios + "intersection.yaml]\nseeds: [1, 1]\n"),
      "field 'seeds': 1 is listed twice");
  has(ErrorOf("scenarios: [" + kScenarios + "intersection.yaml]\nseeds: [1, -2]\n"),
      "s.yaml: field 'seeds': expected seeds >= 0, got -2");
  has(ErrorOf("scenarios: [" + kScenarios +
              "intersection.yaml]\nseeds: [1]\nmethods: [late, "
              "magic]\n"),
      "s.yaml: 'methods': expected none | late");
  has(ErrorOf("scenarios: [" + kScenarios + "intersection.yaml]\nseeds: [1]\naligners: [x]\n"),
      "x");
  has(ErrorOf("scenarios: [/nonexistent/a.yaml]\nseeds: [1]\n"), "field 'scenarios'");
  has(ErrorOf("scenarios: [" + kScenarios +
              "intersection.yaml]\nseeds: [1]\nframes: 10\n"
              "delays_ms: [1000]\n"),
      "field 'delays_ms'");
  has(ErrorOf("scenarios: [" + kScenarios + "intersection.yaml, " + kScenarios +
              "../scenarios/intersection.yaml]\nseeds: [1]\n"),
      "two scenarios named 'intersection'");
  has(ErrorOf("scenarios: [" + kScenarios +
              "intersection.yaml]\nseeds: [1]\n"
              "fusion_weights: {late: x.pt}\n"),
      "fusion_weights.late");
}

// A job's tally: one episode (its seed), the sweep's cells, boxes offset by `offset`.
JobResult FakeJob(const SweepJob& job, double offset) {
  JobResult r;
  r.range = {-40, -40, 40, 40};
  r.description = "scenario x seed " + std::to_string(job.seed) + "; channel y";
  r.settings = {{"seeds", std::to_string(job.seed)}, {"methods", "none,late"}};
  r.seconds = 2.5;
  CooperativeTally& t = r.tally;
  t.episodes.insert(std::to_string(job.seed));
  t.frames = 2;
  t.noise_levels = {0.0, 0.4};
  for (int level = 0; level < 2; ++level) {
    const double noise = t.noise_levels[level];
    for (const char* method : {"none", "late"}) {
      std::optional<calib::AlignerKind> aligner;
      if (std::string(method) == "late") aligner = calib::AlignerKind::kPcm;
      const CellKey key{method, aligner, level};
      for (int k = 0; k < 2; ++k) {
        EvalFrame f;
        f.id = std::to_string(job.seed) + ":" + std::to_string(k);
        Box3d b;
        b.center = {5.0 * k, 1.0, 0.0}, b.size = {4.5, 1.9, 1.6};
        f.ground_truth.push_back({b, true, "car"});
        b.center.x() += offset + noise;
        f.detections.push_back({b, 0.8});
        t.cells[key].frames.push_back(f);
      }
    }
  }
  return r;
}

// Regression: a cell without ground truth (here a range that holds none of the boxes) wrote AP
// 0.000000 into sweep.csv and 0.000 into the Markdown: an empty field and "no ground truth".
TEST(Sweep, ACellWithoutGroundTruthHasNoApInTheCsvAndMarkdown) {
  const SweepConfig sweep = ReadSweepConfig(SweepText(), "s.yaml");
  SweepGroup g;
  g.scenario = "intersection.yaml";
  g.tally = FakeJob(ExpandJobs(sweep)[0], 0.1).tally;
  g.tally.Merge(FakeJob(ExpandJobs(sweep)[1], 0.2).tally, "b.json");
  g.options.range = BevRange{100, 100, 150, 150};
  g.report = MakeCooperativeReport(g.tally, g.options, "s", {});
  SweepResult result;
  result.groups.push_back(g);
  const std::string csv = result.Csv();
  EXPECT_NE(csv.find("\nintersection,,0,late,pcm,0,2,4,0,,,,,,,\n"), std::string::npos) << csv;
  EXPECT_NE(result.Markdown().find("| late | pcm | 0.00 | no ground truth | no ground truth |"),
            std::string::npos)
      << result.Markdown();
}

TEST(Sweep, MergesFinishedJobsAndListsTheRest) {
  const fs::path dir =
      fs::temp_directory_path() / ("codiff_sweep_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const SweepConfig sweep = ReadSweepConfig(SweepText(), "s.yaml");
  const std::vector<SweepJob> jobs = ExpandJobs(sweep);
  for (const SweepJob& job : jobs) {
    if (job.name == "intersection_d0_s22") {
      WriteJobError(dir.string(), sweep, job, "SUMO: no route");
    } else if (job.name != "urban_grid_d100_s23") {  // never run
      WriteJobResult(dir.string(), sweep, job, FakeJob(job, 0.1 * job.index));
    }
  }
  EXPECT_TRUE(JobFinished(dir.string(), sweep, jobs[0]));
  EXPECT_FALSE(JobFinished(dir.string(), sweep, jobs[1]));  // failed: retried on resume
  EXPECT_FALSE(JobFinished(dir.string(), sweep, jobs[11]));
  const SweepResult merged = MergeSweep(sweep, jobs, dir.string());
  ASSERT_EQ(merged.groups.size(), 4u);
  EXPECT_EQ(merged.groups[0].seeds, (std::vector<std::int64_t>{21, 23}));
  EXPECT_EQ(merged.groups[0].report.episodes, 2);
  EXPECT_EQ(merged.groups[0].report.frames, 4);
  EXPECT_EQ(merged.groups[1].delay_ms, 100);
  EXPECT_EQ(merged.groups[3].seeds, (std::vector<std::int64_t>{21, 22}));
  ASSERT_EQ(merged.failed.size(), 1u);
  EXPECT_EQ(merged.failed[0].first.name, "intersection_d0_s22");
  EXPECT_EQ(merged.failed[0].second, "SUMO: no route");
  ASSERT_EQ(merged.missing.size(), 1u);
  EXPECT_EQ(merged.missing[0].name, "urban_grid_d100_s23");
  EXPECT_DOUBLE_EQ(merged.job_seconds, 2.5 * 10);
  // The pooled group's settings name all its seeds; the CSV has a row per group x cell.
  bool seeds_named = false;
  for (const auto& [k, v] : merged.groups[0].report.settings)
    seeds_named |= k == "seeds" && v == "21,23";
  EXPECT_TRUE(seeds_named);
  const std::string csv = merged.Csv();
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 1 + 4 * 4);
  EXPECT_NE(merged.Markdown().find("intersection_d0_s22 failed: SUMO: no route"),
            std::string::npos);
  // Merging is a function of the files: twice gives the same bytes.
  EXPECT_EQ(MergeSweep(sweep, jobs, dir.string()).Csv(), csv);
  // Another sweep's files are refused, not mixed in.
  const SweepConfig other = ReadSweepConfig(SweepText("scan_every: 7\n"), "t.yaml");
  EXPECT_THROW(JobFinished(dir.string(), other, jobs[0]), Error);
  EXPECT_THROW(MergeSweep(other, ExpandJobs(other), dir.string()), Error);
  // A job file cut short holds no result: its job counts as not run (a resume runs it again)
  // and the merge lists it as missing; JSON that is no job file is still refused.
  const std::string whole = ReadFileOrThrow(JobFile(dir.string(), jobs[2]));
  WriteFileAtomically(JobFile(dir.string(), jobs[2]), whole.substr(0, whole.size() / 2));
  EXPECT_FALSE(JobFinished(dir.string(), sweep, jobs[2]));
  const SweepResult cut = MergeSweep(sweep, jobs, dir.string());
  ASSERT_EQ(cut.missing.size(), 2u);
  EXPECT_EQ(cut.missing[0].name, jobs[2].name);
  EXPECT_EQ(cut.groups[0].seeds, (std::vector<std::int64_t>{21}));
  WriteFileAtomically(JobFile(dir.string(), jobs[2]), "{}");
  EXPECT_THROW(JobFinished(dir.string(), sweep, jobs[2]), Error);
  // A job file of an older format (no "format", or another) is refused by name, not misread.
  nlohmann::json old = nlohmann::json::parse(ReadFileOrThrow(JobFile(dir.string(), jobs[0])));
  for (const nlohmann::json& format : {nlohmann::json(), nlohmann::json(1)}) {
    if (format.is_null())
      old.erase("format");
    else
      old["format"] = format;
    WriteFileAtomically(JobFile(dir.string(), jobs[0]), old.dump());
    try {
      JobFinished(dir.string(), sweep, jobs[0]);
      ADD_FAILURE() << "an old job file was read";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("another codiff version"), std::string::npos)
          << e.what();
    }
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace codiff::pipeline
