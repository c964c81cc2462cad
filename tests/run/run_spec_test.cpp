// The run specification: every setting reads and writes under one name, a sweep variant changes
// exactly what it names over its sweep's settings, a job's spec is its variant's with the job's
// scenario, seed and delay, and a bad setting is named as its user wrote it (a flag or a field).
#include "pipeline/run/run_spec.h"

#include <gtest/gtest.h>

#include <string>

#include "pipeline/run/run_episodes.h"
#include "pipeline/run/sweep.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"

namespace codiff::pipeline {
namespace {

const std::string kSource = CODIFF_SOURCE_DIR;
const std::string kScenario = kSource + "/scenarios/intersection.yaml";
const std::string kWeights = kSource + "/tests/golden/models/fusion_attfuse.pt";

std::string ErrorOf(const RunSpec& spec, const SpecSource& where) {
  try {
    spec.Validate(where);
  } catch (const Error& e) {
    return e.what();
  }
  return "accepted";
}

TEST(RunSpec, ReadsBackWhatItWrites) {
  RunSpec spec;
  spec.scenario = kScenario;
  spec.seeds = {3, 4};
  spec.delay_ms = 100;
  spec.link_mbps = 27;
  spec.cooperative.methods = {"none", "late", "codiff"};
  spec.cooperative.calibration.tau2 = 3.5;
  spec.tcm.steps = 4;
  spec.models.fusion["attfuse"] = kWeights;
  const std::string yaml = config::YamlWriter::WriteStruct(spec);
  const RunSpec back = config::ReadConfigText<RunSpec>(yaml, "spec.yaml");
  EXPECT_EQ(config::YamlWriter::WriteStruct(back), yaml);
  EXPECT_EQ(back.seeds, spec.seeds);
  EXPECT_EQ(back.link_mbps, spec.link_mbps);
  EXPECT_EQ(back.cooperative.calibration.tau2, 3.5);
  EXPECT_EQ(back.tcm.steps, 4);
  EXPECT_FALSE(back.tcm.sampler.has_value());  // unset stays unset: the weights' own
  EXPECT_FALSE(back.frames.has_value());
}

TEST(RunSpec, AVariantChangesWhatItNamesOverItsSweep) {
  const SweepConfig sweep = ReadSweepConfig(
      "scenarios: [" + kScenario +
          "]\nseeds: [3, 4]\nmethods: [none, late, attfuse]\naligners: [pcm]\ntau2: 2.5\n"
          "fusion_weights: {attfuse: " +
          kWeights +
          "}\nvariants:\n  - {name: same}\n"
          "  - {name: tighter, tau2: 1.5, min_matches: 4, fusion_weights: {fcooper: " +
          kWeights + "}}\n",
      "s.yaml");
  ASSERT_EQ(sweep.variants.size(), 2u);
  const RunSpec& same = sweep.variants[0].spec;
  const RunSpec& tighter = sweep.variants[1].spec;
  EXPECT_EQ(config::YamlWriter::WriteStruct(same), config::YamlWriter::WriteStruct(sweep.base));
  EXPECT_EQ(tighter.cooperative.calibration.tau2, 1.5);
  EXPECT_EQ(tighter.cooperative.calibration.min_matches, 4);
  EXPECT_EQ(tighter.cooperative.methods, sweep.base.cooperative.methods);
  EXPECT_EQ(tighter.frames, 100);  // the sweep's default, not the scenario's
  // A variant's weights are added to the sweep's, method by method.
  EXPECT_EQ(tighter.models.fusion.size(), 2u);
  EXPECT_EQ(tighter.models.fusion.at("attfuse"), kWeights);

  const std::vector<SweepJob> jobs = ExpandJobs(sweep);
  const RunSpec job = JobSpec(sweep, jobs.back());
  EXPECT_EQ(job.scenario, kScenario);
  EXPECT_EQ(job.seeds, (std::vector<std::int64_t>{4}));
  EXPECT_EQ(job.delay_ms, 0.0);
  EXPECT_EQ(job.cooperative.calibration.tau2, 1.5);
}

TEST(RunSpec, ErrorsNameTheSettingAsItsUserWroteIt) {
  RunSpec spec;
  spec.cooperative.methods = {"none", "late"};
  spec.tcm.steps = 2;
  SpecSource flags;
  flags.source = "codiff run flags";
  flags.name = [](const std::string& key) { return key == "tcm_steps" ? "--tcm-steps" : key; };
  EXPECT_EQ(ErrorOf(spec, flags),
            "--tcm-steps: read by codiff and codiff-latent only, and methods has neither");
  EXPECT_EQ(ErrorOf(spec, SpecSource::Yaml("s.yaml", "variants[2]")),
            "s.yaml: field 'variants[2].tcm_steps': read by codiff and codiff-latent only, and "
            "'variants[2].methods' has neither");
  spec.cooperative.methods = {"codiff"};
  spec.tcm.start = 0;
  EXPECT_EQ(ErrorOf(spec, SpecSource::Yaml("s.yaml")),
            "s.yaml: field 'tcm_steps': expected 1 .. tcm_start + 1 = 1, got 2");
  spec.tcm = {};
  spec.threads = 1000;
  EXPECT_EQ(ErrorOf(spec, SpecSource::Yaml("s.yaml")),
            "s.yaml: field 'threads': expected 1..64, got 1000");
  spec.threads = 2;
  spec.seeds = {5, 6, 5};
  EXPECT_EQ(ErrorOf(spec, SpecSource::Yaml("s.yaml")),
            "s.yaml: field 'seeds': seed 5 given twice (one episode per seed)");
  spec.seeds = {};
  // Two equal noise levels would score each frame twice in one cell.
  spec.cooperative.noise_levels = {0.4, 0.40};
  EXPECT_EQ(ErrorOf(spec, SpecSource::Yaml("s.yaml")),
            "s.yaml: 'noise': expected each level once, got 0.4 twice");
  spec.cooperative.noise_levels = {0.0};
  spec.cooperative.aligners = {calib::AlignerKind::kNone};
  spec.cooperative.calibration.min_matches = 5;
  EXPECT_EQ(ErrorOf(spec, SpecSource::Yaml("s.yaml")),
            "s.yaml: field 'min_matches': read by pcm and roco only, and 'aligners' has neither");
  spec.cooperative.aligners = {calib::AlignerKind::kRoCo};
  EXPECT_EQ(ErrorOf(spec, SpecSource::Yaml("s.yaml")), "accepted");
  spec.models.fusion["late"] = kWeights;
  EXPECT_EQ(ErrorOf(spec, SpecSource::Yaml("s.yaml")),
            "s.yaml: field 'fusion_weights.late': not a feature method");
}

std::string RunErrorOf(const RunSpec& spec) {
  try {
    RunEpisodes(spec, {});
  } catch (const Error& e) {
    return e.what();
  }
  return "accepted";
}

// What only the scenario or the weights can tell is refused before any episode runs.
TEST(RunEpisodes, RefusesAnAttackOnTheEgoAndFusionWeightsAsTheDetector) {
  RunSpec spec;
  spec.scenario = kSource + "/tests/golden/intersection.yaml";
  spec.frames = 5;
  spec.models.detector = kSource + "/tests/golden/models/pointpillars_cpu.pt";
  spec.attackers.push_back(
      config::ReadConfigText<sim::AttackerConfig>("{agents: [0], kind: ghost}", "a"));
  EXPECT_EQ(RunErrorOf(spec),
            "run spec: field 'attackers': agent 0 is the ego, which receives the others' messages "
            "and fuses none of its own (an attacker there would change nothing)");
  spec.attackers.clear();
  spec.models.detector = kWeights;  // AttFuse's
  EXPECT_EQ(RunErrorOf(spec), "run spec: field 'weights': " + kWeights +
                                  " holds weights trained for 'attfuse', not a single-agent "
                                  "detector's (give them as 'fusion_weights' attfuse=FILE)");
}

// A run's delay and a sweep's delays are held to the run's length by one check, in one wording.
TEST(RunEpisodes, ARunsDelayAndASweepsDelaysMustBeShorterThanTheRun) {
  RunSpec spec;
  spec.scenario = kSource + "/tests/golden/intersection.yaml";
  spec.frames = 10;
  spec.delay_ms = 1000;
  EXPECT_EQ(RunErrorOf(spec),
            "run spec: field 'delay_ms': expected less than the run's 10 frames x 100 ms = 1000 "
            "ms, got 1000 ms");
  const auto sweep_error = [](const std::string& delays) {
    try {
      ReadSweepConfig("scenarios: [" + kSource + "/tests/golden/intersection.yaml]\nseeds: [1]\n" +
                          "frames: 10\ndelays_ms: " + delays + "\n",
                      "s.yaml");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(sweep_error("[0, 1000]"),
            "s.yaml: field 'delays_ms': expected less than the run's 10 frames x 100 ms = 1000 "
            "ms, got 1000 ms");
  EXPECT_EQ(sweep_error("[-1]"), "s.yaml: field 'delays_ms': expected delays >= 0, got -1");
  EXPECT_EQ(sweep_error("[999.5]"), "accepted");
}

}  // namespace
}  // namespace codiff::pipeline
