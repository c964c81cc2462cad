// The `codiff` CLI as a user meets it: exit codes, one-line errors, outputs that appear whole or
// not at all, and the effective scenario written next to the output.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "cli_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"
#include "tests/sim/fake_traci_server.h"

namespace codiff {
namespace {
namespace fs = std::filesystem;
using testing_cli::Tree;

const std::string kCodiff = testing_cli::Codiff();  // $CODIFF_CLI: another build
const std::string kScenarios = testing_cli::kScenarios;

std::string Temp(const std::string& name) { return testing_cli::TempIn("codiff_cli_test", name); }

TEST(CodiffTraffic, WritesJsonlAndTheEffectiveScenario) {
  const std::string out = Temp("ok.jsonl");
  fs::remove(out);
  const ProcessResult r = RunProcess({kCodiff, "traffic", kScenarios + "/intersection.yaml",
                                      "--frames", "12", "--seed", "4", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string text = ReadFileOrThrow(out);
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 12);
  EXPECT_EQ(text.rfind("{\"t\":", 0), 0u);
  const std::string effective = ReadFileOrThrow(out + ".scenario.yaml");
  EXPECT_NE(effective.find("random_seed: 4"), std::string::npos) << effective;
  EXPECT_NE(effective.find("frames: 12"), std::string::npos) << effective;
  EXPECT_NE(r.output.find("vehicles per tick  min/median/max"), std::string::npos) << r.output;
}

TEST(CodiffTraffic, BadScenarioFailsWithOneLineAndWritesNothing) {
  const std::string scenario = Temp("bad.yaml");
  std::ofstream(scenario) << "name: bad\nnetwork: {kind: grid}\nagents: {conected_vehicles: 3}\n";
  const std::string out = Temp("bad.jsonl");
  fs::remove(out);
  const ProcessResult r = RunProcess({kCodiff, "traffic", scenario, "--out", out});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: " + scenario +
                          ":3: unknown key 'agents.conected_vehicles' (allowed here: "
                          "connected_vehicles, ids, classes, selection, replacement, comm_range, "
                          "mount)\n");
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out + ".scenario.yaml"));
}

TEST(CodiffTraffic, FailureAfterStartLeavesNoPartialOutput) {
  // 30 connected vehicles do not exist in the intersection after 5 s: SUMO has run by then.
  const std::string scenario = Temp("many.yaml");
  std::ofstream(scenario) << "name: many\nnetwork:\n  kind: plain\n  plain:\n    nodes: "
                          << kScenarios
                          << "/networks/intersection.nod.xml\n    edges: " << kScenarios
                          << "/networks/intersection.edg.xml\n"
                          << "demand: {warmup: 5}\nagents: {connected_vehicles: 30}\n";
  const std::string out = Temp("many.jsonl");
  fs::remove(out);
  const ProcessResult r = RunProcess({kCodiff, "traffic", scenario, "--out", out});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.output.find("'agents.connected_vehicles': 30 connected vehicles requested"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(out));
  for (const auto& entry : fs::directory_iterator(fs::path(out).parent_path())) {
    EXPECT_EQ(entry.path().string().find("many.jsonl"), std::string::npos) << entry.path();
  }
}

// Files in `dir` whose names contain `part` (finished outputs and temporaries alike).
std::vector<std::string> FilesNamed(const std::string& dir, const std::string& part) {
  std::vector<std::string> found;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name.find(part) != std::string::npos) found.push_back(name);
  }
  return found;
}

std::string IntersectionScenario(const std::string& name, const std::string& extra) {
  std::string path = Temp(name + ".yaml");
  std::ofstream(path) << "name: " << name
                      << "\nnetwork:\n  kind: plain\n  plain:\n    nodes: " << kScenarios
                      << "/networks/intersection.nod.xml\n    edges: " << kScenarios
                      << "/networks/intersection.edg.xml\n"
                      << extra;
  return path;
}

TEST(CodiffTraffic, UnreachableTraciServerIsAOneLineErrorAndLeavesNoFiles) {
  // Nothing listens there: libtraci retries for 10 s, then must not die of SIGPIPE (exit 141).
  const int port = FindFreeLoopbackPort();
  const std::string scenario = IntersectionScenario(
      "unreachable", "demand: {warmup: 1}\nsumo: {backend: traci, host: 127.0.0.1, port: " +
                         std::to_string(port) + "}\n");
  const std::string out = Temp("unreachable.jsonl");
  const std::string dir = fs::path(out).parent_path().string();
  for (const std::string& stale : FilesNamed(dir, "unreachable.jsonl"))
    fs::remove(dir + "/" + stale);
  const ProcessResult r = RunProcess({kCodiff, "traffic", scenario, "--out", out});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  const std::string expected = "codiff: error: " + scenario +
                               ": cannot connect to SUMO at 127.0.0.1:" + std::to_string(port) +
                               " (sumo.host, sumo.port): Connection refused";
  EXPECT_NE(r.output.find(expected), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("Retrying"), std::string::npos) << r.output;
  EXPECT_EQ(FilesNamed(dir, "unreachable.jsonl"), std::vector<std::string>{});
}

// A server that is not TraCI, or stops answering, must end the run with one line, not abort
// (SUMO's socket code asserts on a length <= 4: exit 134) or wait forever.
TEST(CodiffTraffic, AMisbehavingTraciServerIsAOneLineErrorAndLeavesNoFiles) {
  struct Case {
    std::string name, answer, expected;
  };
  const std::vector<Case> cases = {
      {"garbage", std::string(4, '\xff') + "garbage",
       "the server sent a message of -1 bytes (a TraCI message has 5 .. 67108864): is it a TraCI "
       "server? (sumo.host, sumo.port)"},
      {"silent", "", "no answer within 1 s (sumo.timeout)"},
  };
  for (const Case& c : cases) {
    testing::FakeTraciServer server([&](int fd) {
      testing::FakeTraciServer::Receive(fd, 4);  // the start of libtraci's first request
      testing::FakeTraciServer::Send(fd, c.answer);
      testing::FakeTraciServer::Receive(fd, 1 << 20);  // then nothing until codiff hangs up
    });
    const std::string scenario = IntersectionScenario(
        c.name, "demand: {warmup: 1}\nsumo: {backend: traci, timeout: 1, port: " +
                    std::to_string(server.port()) + "}\n");
    const std::string out = Temp(c.name + ".jsonl");
    const std::string dir = fs::path(out).parent_path().string();
    for (const std::string& stale : FilesNamed(dir, c.name + ".jsonl"))
      fs::remove(dir + "/" + stale);
    const ProcessResult r = RunProcess({kCodiff, "traffic", scenario, "--out", out});
    EXPECT_EQ(r.exit_code, 1) << r.output;
    const std::string expected = "codiff: error: " + scenario +
                                 ": SUMO at 127.0.0.1:" + std::to_string(server.port()) + ": " +
                                 c.expected + "\n";
    EXPECT_NE(r.output.find(expected), std::string::npos) << r.output;
    EXPECT_EQ(FilesNamed(dir, c.name + ".jsonl"), std::vector<std::string>{});
  }
}

TEST(CodiffTraffic, ALongWarmUpShowsProgress) {
  // 3100 steps of 0.1 s: long enough for a bar, short enough for the intersection (a few s).
  const std::string scenario = IntersectionScenario("long_warmup", "demand: {warmup: 310}\n");
  const ProcessResult r =
      RunProcess({kCodiff, "traffic", scenario, "--frames", "1", "--out", Temp("w.jsonl")});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("warm-up [##############################] 3100/3100"), std::string::npos)
      << r.output;
}

TEST(CodiffCli, BadFlagValuesNameTheFlagOnOneLine) {
  const std::string scenario = kScenarios + "/intersection.yaml";
  auto error_of = [](const std::vector<std::string>& args) {
    std::vector<std::string> command{kCodiff};
    command.insert(command.end(), args.begin(), args.end());
    const ProcessResult r = RunProcess(command);
    EXPECT_NE(r.exit_code, 0) << r.output;
    return r.output;
  };
  // --frames 0 used to blame the scenario file; CLI11's own checks printed "Value 0 not in range
  // 0.000000 to 1797693...".
  EXPECT_EQ(error_of({"traffic", scenario, "--frames", "0"}),
            "codiff: error: --frames: expected an integer >= 1, got 0\n");
  EXPECT_EQ(error_of({"traffic", scenario, "--seed", "-1"}),
            "codiff: error: --seed: expected an integer >= 0, got -1\n");
  EXPECT_EQ(error_of({"scan", scenario, "--out", Temp("x.pcd"), "--sensor", "bogus"}),
            "codiff: error: --sensor: expected vlp16 | hdl32 | hdl64 | vls128 | os1-64 | os1-128 | "
            "generic, got 'bogus'\n");
  // A frame no scenario reaches (at most 1 000 000 ticks) would run for days before failing.
  EXPECT_EQ(error_of({"scan", scenario, "--out", Temp("x.pcd"), "--frame", "100000000"}),
            "codiff: error: --frame: expected an integer in 0..999999, got 100000000\n");
  // Every command's numeric and choice flags, through the same checks.
  EXPECT_EQ(error_of({"run", scenario, "--tau2", "-1"}),
            "codiff: error: --tau2: expected a number > 0, got -1\n");
  EXPECT_EQ(error_of({"run", scenario, "--min-matches", "0"}),
            "codiff: error: --min-matches: expected an integer >= 1, got 0\n");
  EXPECT_EQ(error_of({"run", scenario, "--delay", "-5"}),
            "codiff: error: --delay: expected a number >= 0, got -5\n");
  EXPECT_EQ(error_of({"simulate", scenario, "--out", Temp("d"), "--frames", "0"}),
            "codiff: error: --frames: expected an integer >= 1, got 0\n");
  EXPECT_EQ(error_of({"detect", scenario, "--png-frame", "-2"}),
            "codiff: error: --png-frame: expected an integer >= 0, got -2\n");
  EXPECT_EQ(error_of({"train", "detector", "--out", Temp("t"), "--steps", "0"}),
            "codiff: error: --steps: expected an integer >= 1, got 0\n");
  // Stage ae starts a TCM over AttFuse's weights or a TCM's, not over a bare detector's.
  const std::string models = std::string(CODIFF_SOURCE_DIR) + "/models";
  EXPECT_NE(error_of({"train", "tcm", "--stage", "ae", "--scenario", scenario, "--out", Temp("t"),
                      "--init", models + "/pointpillars_cpu.pt"})
                .find("; stage ae starts from AttFuse's (the TCM's base fusion"),
            std::string::npos);
  EXPECT_NE(error_of({"train", "tcm", "--stage", "diffusion", "--scenario", scenario, "--out",
                      Temp("t"), "--init", models + "/fusion_attfuse.pt"})
                .find("'attfuse'; stage diffusion continues weights trained for codiff"),
            std::string::npos);
  EXPECT_EQ(error_of({"calib-bench", "--boxes", "q"}),
            "codiff: error: --boxes: expected gt | detector | both, got 'q'\n");
  EXPECT_EQ(error_of({"eval", "--detections", "a", "--gt", "b", "--sorting", "x"}),
            "codiff: error: --sorting: expected global | local, got 'x'\n");
  // The help says what is accepted: 0 frames is not NONNEGATIVE's promise.
  const ProcessResult help = RunProcess({kCodiff, "traffic", "--help"});
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.output.find("--frames INT:POSITIVE"), std::string::npos) << help.output;
}

// Runs `codiff traffic` until it writes ticks, sends `signal_number`, and expects nothing of
// its output left, finished or temporary.
void ExpectInterruptLeavesNothing(int signal_number) {
  std::signal(SIGINT, SIG_DFL);  // a shell may start us with SIGINT ignored; the child inherits it
  // One name per signal: ctest runs the SIGINT and SIGTERM cases at the same time.
  const std::string name = "interrupted_" + std::to_string(signal_number) + ".jsonl";
  const std::string out = Temp(name);
  const std::string dir = fs::path(out).parent_path().string();
  for (const std::string& stale : FilesNamed(dir, name)) fs::remove(dir + "/" + stale);
  BackgroundProcess run(
      {kCodiff, "traffic", kScenarios + "/intersection.yaml", "--frames", "100000", "--out", out});
  const std::string tmp = out + ".tmp." + std::to_string(run.pid());
  for (int i = 0; i < 600 && !(fs::exists(tmp) && fs::file_size(tmp) > 0); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_TRUE(fs::exists(tmp)) << "the run never started writing";
  kill(run.pid(), signal_number);
  for (int i = 0; i < 100 && fs::exists(tmp); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  run.Stop();
  EXPECT_EQ(FilesNamed(dir, name), std::vector<std::string>{});
}

TEST(CodiffTraffic, SigintLeavesNoTemporaryFiles) { ExpectInterruptLeavesNothing(SIGINT); }
TEST(CodiffTraffic, SigtermLeavesNoTemporaryFiles) { ExpectInterruptLeavesNothing(SIGTERM); }

TEST(CodiffTraffic, RouteGenerationLeavesOnlyTheCachedFiles) {
  // duarouter wrote tmp<pid>-*.rou.alt.xml (1-7 MB) next to every route file it made.
  const std::string cache = Temp("fresh_cache");
  fs::remove_all(cache);
  const char* previous = std::getenv("CODIFF_CACHE_DIR");
  const std::string saved = previous != nullptr ? previous : "";
  setenv("CODIFF_CACHE_DIR", cache.c_str(), 1);
  const ProcessResult r =
      RunProcess({kCodiff, "traffic", IntersectionScenario("fresh", "demand: {warmup: 10}\n"),
                  "--frames", "1", "--out", Temp("fresh.jsonl")});
  if (previous != nullptr) {
    setenv("CODIFF_CACHE_DIR", saved.c_str(), 1);
  } else {
    unsetenv("CODIFF_CACHE_DIR");
  }
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::vector<std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(cache)) {
    if (entry.is_regular_file()) files.push_back(fs::relative(entry.path(), cache).string());
  }
  std::sort(files.begin(), files.end());
  ASSERT_EQ(files.size(), 2u) << ::testing::PrintToString(files);
  EXPECT_EQ(files[0].rfind("networks/fresh-", 0), 0u) << files[0];
  EXPECT_EQ(files[1].rfind("routes/fresh-", 0), 0u) << files[1];
}

// An unknown subcommand fails with one line naming it, with or without --help; a known one's
// --help shows its own usage.
TEST(CodiffCli, AnUnknownSubcommandFailsWithOrWithoutHelp) {
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{kCodiff, "NOSUCH"}, {kCodiff, "NOSUCH", "--help"}}) {
    const ProcessResult r = RunProcess(args);
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_EQ(r.output.rfind("codiff: error: unknown subcommand 'NOSUCH' (expected one of traffic, "
                             "scan, ",
                             0),
              0u)
        << r.output;
  }
  const ProcessResult run = RunProcess({kCodiff, "run", "--help"});
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_NE(run.output.find("--tcm-steps"), std::string::npos) << run.output;
  EXPECT_EQ(RunProcess({kCodiff, "--help"}).exit_code, 0);
}

// CODIFF_MODELS_DIR is where the weights are, and the only place: a folder that is not there is
// an error, not a fallback to the checkout's models.
TEST(CodiffCli, AModelsDirThatIsNotThereIsAnError) {
  ASSERT_EQ(setenv("CODIFF_MODELS_DIR", "/no/such/models", 1), 0);
  const ProcessResult r = RunProcess(
      {kCodiff, "run", kScenarios + "/intersection.yaml", "--frames", "2", "--methods", "none"});
  unsetenv("CODIFF_MODELS_DIR");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: CODIFF_MODELS_DIR: '/no/such/models' is not a folder\n");
}

// `codiff eval --baseline` pairs the two methods' frames: a frame only one detections file
// lists would count as all missed by the other, so the differences use the frames both list and
// say what was left out; with none in common there is nothing to pair.
TEST(CodiffEval, ABaselineMissingFramesIsPairedOnTheFramesBothHave) {
  const std::string box = R"({"center": [5, 0, 0], "size": [4.5, 1.9, 1.6], "yaw": 0)";
  const auto frames = [&box](const std::vector<std::string>& ids, bool scored) {
    std::string json = R"({"frames": [)";
    for (const std::string& id : ids) {
      json += (json.back() == '[' ? "" : ", ") + std::string(R"({"id": ")") + id +
              R"(", "boxes": [)" + box + (scored ? R"(, "score": 0.9})" : "}") + "]}";
    }
    return json + "]}";
  };
  const std::string gt = Temp("eval_gt.json"), det = Temp("eval_det.json");
  const std::string baseline = Temp("eval_baseline.json"), out = Temp("eval_paired");
  WriteFileAtomically(gt, frames({"a:0", "a:1", "b:0", "b:1"}, false));
  WriteFileAtomically(det, frames({"a:0", "a:1", "b:0", "b:1"}, true));
  WriteFileAtomically(baseline, frames({"a:0", "b:0"}, true));  // a:1 and b:1 not there
  ProcessResult r = RunProcess(
      {kCodiff, "eval", "--detections", det, "--gt", gt, "--baseline", baseline, "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(
      r.output.find("codiff: --baseline: 2 frames of " + det + " are missing from " + baseline +
                    " and 0 of the baseline's from the detections; the "
                    "baseline's AP and the paired differences and intervals use only the "
                    "2 frames both have\n"),
      std::string::npos)
      << r.output;
  // Both find every box of the frames both have: no difference (not +0.5 from frames only the
  // detections list).
  EXPECT_NE(r.output.find("baseline " + baseline + ": AP@0.5 1.000, AP@0.7 1.000"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("AP@0.5 minus baseline, 95 % interval: +0.000"), std::string::npos)
      << r.output;
  const std::string json = ReadFileOrThrow(out + ".json");
  for (const char* field : {R"("frames_both_have": 2)", R"("missing_from_baseline": 2)",
                            R"("missing_from_detections": 0)", R"("note": ")"}) {
    EXPECT_NE(json.find(field), std::string::npos) << field << "\n" << json;
  }
  WriteFileAtomically(det, frames({"a:1", "b:1"}, true));
  r = RunProcess({kCodiff, "eval", "--detections", det, "--gt", gt, "--baseline", baseline});
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_EQ(r.output, "codiff: error: --baseline: no frame is in both " + det + " (2 frames) and " +
                          baseline + " (2 frames): a paired comparison needs frames both have\n");
}

// Regression: paper.md echoed `codiff paper --out DIR [--quick] [--studies ...]` and left out
// --seeds and --frames, so the echo made another study than the one above it. Now every flag
// given, quoted for a shell, and the echo, run as it reads, remakes the same paper (resumed).
TEST(CodiffPaper, PaperMdEchoesTheCommandThatRemakesIt) {
  const std::string out = Temp("paper echo");  // a space: the echo must quote it
  fs::remove_all(out);
  const ProcessResult r = RunProcess({kCodiff, "paper", "--quick", "--studies", "tau2", "--seeds",
                                      "21", "--frames", "10", "--out", out});
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string md = ReadFileOrThrow(out + "/paper.md");
  const std::string echo =
      "codiff paper --out '" + out + "' --quick --seeds 21 --frames 10 --studies tau2";
  ASSERT_NE(md.find("`" + echo + "`: seeds 21, 10 ticks"), std::string::npos) << md;
  const std::string json = ReadFileOrThrow(out + "/paper.json");
  const ProcessResult again = RunProcess({"sh", "-c", kCodiff + echo.substr(6)});
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("2 resumed"), std::string::npos) << again.output;
  EXPECT_EQ(ReadFileOrThrow(out + "/paper.json"), json);
}

TEST(CodiffTraffic, BadFlagsAreRejected) {
  const ProcessResult r =
      RunProcess({kCodiff, "traffic", kScenarios + "/intersection.yaml", "--frames", "-3"});
  EXPECT_NE(r.exit_code, 0);
  const ProcessResult missing = RunProcess({kCodiff, "traffic", "/nope.yaml"});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_EQ(missing.output, "codiff: error: /nope.yaml: cannot open scenario file\n");
}

}  // namespace
}  // namespace codiff

namespace codiff {
namespace {

TEST(CodiffSimulate, AKilledRunResumesToTheSameBytesAsAnUninterruptedOne) {
  const std::string whole = Temp("dataset_whole");
  const std::string resumed = Temp("dataset_resumed");
  fs::remove_all(whole);
  fs::remove_all(resumed);
  const std::vector<std::string> command{
      kCodiff, "simulate", kScenarios + "/intersection.yaml", "--frames", "6", "--split", "test"};
  auto with_out = [&](const std::string& out) {
    std::vector<std::string> c = command;
    c.insert(c.end(), {"--out", out});
    return c;
  };
  const ProcessResult r = RunProcess(with_out(whole));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("frames 6 (6 written, 0 already complete)"), std::string::npos)
      << r.output;

  {
    // Kill a second run once it has written its first frames.
    BackgroundProcess run(with_out(resumed));
    const std::string marker = resumed + "/test/intersection/world_000001.json";
    for (int i = 0; i < 600 && !fs::exists(marker); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ASSERT_TRUE(fs::exists(marker));
    run.Stop();
  }
  EXPECT_FALSE(fs::exists(resumed + "/test/intersection/manifest.json"));
  const ProcessResult again = RunProcess(with_out(resumed));
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_EQ(again.output.find("0 already complete"), std::string::npos) << again.output;

  const auto a = Tree(whole);
  const auto b = Tree(resumed);
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [name, bytes] : a) {
    ASSERT_EQ(b.count(name), 1u) << name;
    EXPECT_TRUE(b.at(name) == bytes) << name;
  }
  EXPECT_EQ(a.count("test/intersection/-1/000005.pcd"), 1u);
  EXPECT_EQ(a.count("test/intersection/manifest.json"), 1u);
}

TEST(CodiffSimulate, BadSplitIsRejected) {
  const ProcessResult r = RunProcess({kCodiff, "simulate", kScenarios + "/intersection.yaml",
                                      "--out", Temp("x"), "--split", "val"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "codiff: error: --split: expected train | validate | test, got 'val'\n");
}

}  // namespace
}  // namespace codiff
