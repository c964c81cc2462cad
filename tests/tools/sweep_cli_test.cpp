// `codiff sweep` as a user meets it: a sweep's pooled AP is the AP `codiff run --seeds` gives on
// the same scenario, seeds and delay; a sweep restarted after losing a job or with a job file cut
// short reruns only those jobs and merges to the same bytes; a restart refuses a scenario or
// weights file changed since; two ranks under mpirun give the serial run's results, and share out
// what is left when resumed; a job that fails at run time is recorded and the others finish; a
// bad sweep file fails before any job.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"

namespace codiff {
namespace {

namespace fs = std::filesystem;

const std::string kCodiff = testing_cli::Codiff();  // $CODIFF_CLI: another build

// Two seeds x two delays of a short intersection episode, late fusion with and without PCM.
std::string TinySweep(const std::string& extra_scenario = "") {
  return "scenarios: [" + testing_cli::kScenarios + "/intersection.yaml" +
         (extra_scenario.empty() ? "" : ", " + extra_scenario) +
         "]\nseeds: [3, 4]\nnoise: [0.4]\ndelays_ms: [0, 100]\nmethods: [none, late]\n"
         "aligners: [none, pcm]\nframes: 12\nscan_every: 4\n";
}

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = testing_cli::TempIn("codiff_sweep_cli_test", name);
  WriteFileAtomically(path, text);
  return path;
}

ProcessResult Sweep(const std::string& file, const std::string& out) {
  return RunProcess({kCodiff, "sweep", file, "--out", out});
}

// `codiff run` over the tiny sweep's episodes at 100 ms (seeds 3 and 4, σ 0.4, none and late):
// its report.
nlohmann::json TinyRun(const std::string& name, const std::string& aligners,
                       const std::vector<std::string>& extra = {}) {
  const std::string out = testing_cli::TempIn("codiff_sweep_cli_test", name);
  std::vector<std::string> args{kCodiff, "run", testing_cli::kScenarios + "/intersection.yaml"};
  for (const char* flag : {"--seeds", "3,4", "--noise", "0.4", "--delay", "100", "--methods",
                           "none,late", "--frames", "12", "--scan-every", "4", "--threads", "1"}) {
    args.emplace_back(flag);
  }
  args.insert(args.end(), {"--aligners", aligners, "--out", out});
  args.insert(args.end(), extra.begin(), extra.end());
  const ProcessResult r = RunProcess(args);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  return nlohmann::json::parse(ReadFileOrThrow(out + ".json"));
}

TEST(CodiffSweep, PoolsSeedsAsCodiffRunDoesAndResumesToTheSameBytes) {
  const std::string file = Write("tiny.yaml", TinySweep());
  const std::string out = testing_cli::TempIn("codiff_sweep_cli_test", "serial");
  fs::remove_all(out);
  const ProcessResult r = Sweep(file, out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string csv = ReadFileOrThrow(out + "/sweep.csv");
  // The group at 100 ms against one `codiff run` over both seeds.
  const nlohmann::json report = TinyRun("run", "none,pcm");
  const nlohmann::json merged = nlohmann::json::parse(ReadFileOrThrow(out + "/sweep.json"));
  ASSERT_EQ(merged["groups"].size(), 2u);
  const nlohmann::json& group = merged["groups"][1];
  EXPECT_EQ(group["delay_ms"], 100);
  ASSERT_EQ(group["report"]["rows"].size(), report["rows"].size());
  for (std::size_t i = 0; i < report["rows"].size(); ++i) {
    const nlohmann::json &a = group["report"]["rows"][i], &b = report["rows"][i];
    EXPECT_EQ(a["method"], b["method"]);
    EXPECT_EQ(a["ap50"], b["ap50"]) << a["method"] << " " << a["aligner"];
    EXPECT_EQ(a["ap70"], b["ap70"]) << a["method"] << " " << a["aligner"];
    EXPECT_EQ(a["ap50_interval"], b["ap50_interval"]);
  }
  EXPECT_EQ(group["report"]["comparisons"], report["comparisons"]);
  // Lose one job (as a sweep killed while running it would) and cut another's file short (as a
  // kill while copying the folder would): only those two jobs run again, the cut one said so.
  fs::remove(out + "/jobs/intersection_d100_s4.json");
  const std::string cut = out + "/jobs/intersection_d0_s4.json";
  WriteFileAtomically(cut, ReadFileOrThrow(cut).substr(0, 1000));
  const std::string kept = ReadFileOrThrow(out + "/jobs/intersection_d0_s3.json");
  const ProcessResult again = Sweep(file, out);
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("2 resumed"), std::string::npos) << again.output;
  EXPECT_NE(again.output.find("codiff: " + cut + ": unreadable job file, cut short?"),
            std::string::npos)
      << again.output;
  EXPECT_EQ(ReadFileOrThrow(out + "/jobs/intersection_d0_s3.json"), kept);
  EXPECT_EQ(ReadFileOrThrow(out + "/sweep.csv"), csv);
}

// The shipped intersection scenario as this test's own file `name` (its network files named where
// they are shipped), for a test to change.
std::string OwnIntersection(const std::string& name) {
  std::string scenario = ReadFileOrThrow(testing_cli::kScenarios + "/intersection.yaml");
  for (std::size_t at = scenario.find("networks/"); at != std::string::npos;
       at = scenario.find("networks/", at + 1)) {
    scenario.replace(at, 0, testing_cli::kScenarios + "/");
    at += testing_cli::kScenarios.size() + 1;
  }
  return Write(name, scenario);
}

TEST(CodiffSweep, ResumeRefusesAScenarioOrWeightsFileChangedSince) {
  const std::string scenario = OwnIntersection("changing.yaml");
  const std::string weights = testing_cli::TempIn("codiff_sweep_cli_test", "changing.pt");
  const std::string models = std::string(CODIFF_SOURCE_DIR) + "/models/";
  fs::copy_file(models + "pointpillars_cpu.pt", weights, fs::copy_options::overwrite_existing);
  const std::string file =
      Write("changing_sweep.yaml",
            "scenarios: [" + scenario + "]\nseeds: [3]\nnoise: [0.4]\ndelays_ms: [0]\n" +
                "methods: [none, late]\naligners: [none]\nframes: 12\nscan_every: 4\n" +
                "weights: " + weights + "\n");
  const std::string out = testing_cli::TempIn("codiff_sweep_cli_test", "changing");
  fs::remove_all(out);
  ASSERT_EQ(Sweep(file, out).exit_code, 0);
  // The same paths, other bytes: another training's weights, then an edited scenario.
  const std::string original_scenario = ReadFileOrThrow(scenario);
  const std::string original_weights = ReadFileOrThrow(weights);
  fs::copy_file(models + "pointpillars_early.pt", weights, fs::copy_options::overwrite_existing);
  ProcessResult r = Sweep(file, out);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("its job read " + weights + ", which has changed since"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("start the sweep fresh with another --out"), std::string::npos);
  WriteFileAtomically(weights, original_weights);
  WriteFileAtomically(scenario, original_scenario + "# edited\n");
  r = Sweep(file, out);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("its job read " + scenario + ", which has changed since"),
            std::string::npos)
      << r.output;
  // Both as they were: the job resumes.
  WriteFileAtomically(scenario, original_scenario);
  r = Sweep(file, out);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("1 resumed"), std::string::npos) << r.output;
}

TEST(CodiffSweep, AVariantRunsAsCodiffRunWithItsFlags) {
  // Two variants of the same episodes: PCM with τ2 = 3 m, Eq. 3's nearest box for a match and
  // 4 matches at least, and an attacker; the first must be `codiff run --tau2 3 --similarity
  // nearest --min-matches 4` bit for bit.
  const std::string file =
      Write("variants.yaml",
            "scenarios: [" + testing_cli::kScenarios +
                "/intersection.yaml]\nseeds: [3, 4]\nnoise: [0.4]\ndelays_ms: [100]\n"
                "methods: [none, late]\naligners: [pcm]\nframes: 12\nscan_every: 4\nvariants:\n"
                "  - {name: near3, tau2: 3, similarity: nearest, min_matches: 4}\n"
                "  - {name: ghost, attackers: [{agents: [1], kind: ghost, count: 5}]}\n");
  const std::string out = testing_cli::TempIn("codiff_sweep_cli_test", "variants");
  fs::remove_all(out);
  const ProcessResult r = Sweep(file, out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(out + "/jobs/intersection_near3_d100_s3.json"));
  EXPECT_TRUE(fs::exists(out + "/jobs/intersection_ghost_d100_s4.json"));
  const nlohmann::json report =
      TinyRun("run_near3", "pcm", {"--tau2", "3", "--similarity", "nearest", "--min-matches", "4"});
  const nlohmann::json merged = nlohmann::json::parse(ReadFileOrThrow(out + "/sweep.json"));
  ASSERT_EQ(merged["groups"].size(), 2u);
  EXPECT_EQ(merged["groups"][0]["variant"], "near3");
  EXPECT_EQ(merged["groups"][1]["variant"], "ghost");
  EXPECT_EQ(merged["groups"][0]["report"]["configuration"]["calibration.min_matches"], "4");
  const nlohmann::json& rows = merged["groups"][0]["report"]["rows"];
  ASSERT_EQ(rows.size(), report["rows"].size());
  for (std::size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(rows[i]["ap50"], report["rows"][i]["ap50"]) << rows[i]["method"];
    EXPECT_EQ(rows[i]["ap70"], report["rows"][i]["ap70"]) << rows[i]["method"];
  }
  // The attacker's variant ran with its attacker: the defence saw it.
  const std::string md = ReadFileOrThrow(out + "/sweep.md");
  EXPECT_NE(md.find("## intersection, variant ghost, delay 100 ms"), std::string::npos) << md;
  EXPECT_EQ(merged["groups"][1]["report"]["configuration"]["channel.attackers"], "ghost agents 1");
  // The report's source line names the attacker as its settings do.
  const std::string source = merged["groups"][1]["report"]["source"];
  EXPECT_NE(source.find("; attacker ghost agents 1; "), std::string::npos) << source;
}

bool HasMpirun() { return RunProcess({"sh", "-c", "command -v mpirun"}).exit_code == 0; }

TEST(CodiffSweep, TwoRanksUnderMpirunGiveTheSerialResults) {
  if (!HasMpirun()) GTEST_SKIP() << "mpirun not found: install openmpi-bin (tools/setup.sh does)";
  const std::string file = Write("tiny_mpi.yaml", TinySweep());
  const std::string serial = testing_cli::TempIn("codiff_sweep_cli_test", "mpi_serial");
  const std::string ranks = testing_cli::TempIn("codiff_sweep_cli_test", "mpi_two");
  fs::remove_all(serial), fs::remove_all(ranks);
  ASSERT_EQ(Sweep(file, serial).exit_code, 0);
  // OpenMPI refuses root unless told; the test may run as root in a container.
  const ProcessResult r =
      RunProcess({"env", "OMPI_ALLOW_RUN_AS_ROOT=1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1", "mpirun",
                  "-n", "2", "--oversubscribe", kCodiff, "sweep", file, "--out", ranks});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("sweep rank 1/2"), std::string::npos) << r.output;
  EXPECT_EQ(ReadFileOrThrow(ranks + "/sweep.csv"), ReadFileOrThrow(serial + "/sweep.csv"));
  EXPECT_EQ(ReadFileOrThrow(ranks + "/sweep.md"), ReadFileOrThrow(serial + "/sweep.md"));
  for (const char* job : {"intersection_d0_s3", "intersection_d0_s4", "intersection_d100_s3",
                          "intersection_d100_s4"}) {
    EXPECT_TRUE(fs::exists(ranks + "/jobs/" + job + ".json")) << job;
  }
  // Resumed without the two jobs rank 0 ran (jobs 0 and 2 of 4), the ranks share them out: one
  // each, not both on rank 0 while rank 1 waits.
  fs::remove(ranks + "/jobs/intersection_d0_s3.json");
  fs::remove(ranks + "/jobs/intersection_d100_s3.json");
  const ProcessResult resumed =
      RunProcess({"env", "OMPI_ALLOW_RUN_AS_ROOT=1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1", "mpirun",
                  "-n", "2", "--oversubscribe", kCodiff, "sweep", file, "--out", ranks});
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  for (const char* rank : {"rank 0/2", "rank 1/2"}) {
    EXPECT_NE(resumed.output.find(std::string(rank) + " [##############################] 1/1"),
              std::string::npos)
        << resumed.output;
  }
  EXPECT_EQ(ReadFileOrThrow(ranks + "/sweep.csv"), ReadFileOrThrow(serial + "/sweep.csv"));
}

TEST(CodiffSweep, AFailedJobIsRecordedAndTheOthersFinish) {
  // Loads and validates, but its roadside unit names a junction the built network lacks: the
  // job fails when it starts SUMO.
  std::string scenario = ReadFileOrThrow(testing_cli::kScenarios + "/intersection.yaml");
  for (const std::string from : {"networks/", "name: intersection", "junction: C"}) {
    const std::string to = from == "networks/"            ? testing_cli::kScenarios + "/networks/"
                           : from == "name: intersection" ? std::string("name: broken")
                                                          : std::string("junction: NOPE");
    const std::size_t at = scenario.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    scenario.replace(at, from.size(), to);
    if (from == "networks/") {  // both network files
      const std::size_t second = scenario.find(from, at + to.size());
      ASSERT_NE(second, std::string::npos);
      scenario.replace(second, from.size(), to);
    }
  }
  const std::string broken = Write("broken.yaml", scenario);
  const std::string file = Write("with_broken.yaml", TinySweep(broken));
  const std::string out = testing_cli::TempIn("codiff_sweep_cli_test", "broken");
  fs::remove_all(out);
  const ProcessResult r = Sweep(file, out);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("4 of 8 jobs have no result"), std::string::npos) << r.output;
  const nlohmann::json merged = nlohmann::json::parse(ReadFileOrThrow(out + "/sweep.json"));
  EXPECT_EQ(merged["groups"].size(), 2u);  // intersection's two delays
  ASSERT_EQ(merged["failed"].size(), 4u);
  EXPECT_NE(merged["failed"][0]["error"].get<std::string>().find("no junction 'NOPE'"),
            std::string::npos)
      << merged["failed"][0].dump();
  EXPECT_NE(ReadFileOrThrow(out + "/sweep.md").find("broken_d0_s3 failed"), std::string::npos);
}

TEST(CodiffSweep, ABadSweepFileFailsBeforeAnyJob) {
  const std::string out = testing_cli::TempIn("codiff_sweep_cli_test", "bad");
  fs::remove_all(out);
  const std::string unknown = Write("unknown.yaml", TinySweep() + "colour: red\n");
  ProcessResult r = Sweep(unknown, out);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find(unknown + ":9: unknown key 'colour'"), std::string::npos) << r.output;
  const std::string method =
      Write("method.yaml", "scenarios: [" + testing_cli::kScenarios +
                               "/intersection.yaml]\nseeds: [1]\nmethods: [late, magic]\n");
  r = Sweep(method, out);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("method.yaml: 'methods': expected none | late"), std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(out));  // nothing written
  r = RunProcess({kCodiff, "sweep", "--help"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("codiff sweep [OPTIONS] sweep"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace codiff
