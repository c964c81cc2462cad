// The online runner's numbers before and after a change to how it is written: a small fixed
// scene (intersection, seed 3, ticks 0, 5, 10, σ 0 and 0.4) whose AP per cell was recorded with
// the runner of commit 83d36fe. A refactor of CooperativeRunner must reproduce them; a change
// that means to move them updates this table and says why in its commit.
#include <gtest/gtest.h>

#include <cmath>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "cli_support.h"
#include "sim/base/files.h"
#include "sim/base/process.h"

namespace codiff {
namespace {

struct Golden {
  const char* method;
  const char* aligner;
  double noise, ap50, ap70;
  double pose_error_after_m;  ///< median over honest senders
  double mbit_per_message;
  int honest_boxes_dropped;  ///< by the defence's free-space check
};

// From: codiff run scenarios/intersection.yaml --weights models/pointpillars_cpu.pt
//   --early-weights models/pointpillars_early.pt --seed 3 --frames 15 --scan-every 5
//   --noise 0,0.4 --methods none,late,early --aligners none,pcm --threads 2
// (98 ground-truth boxes, 6 honest messages per cell, none refused, no honest box dropped), with
// the detector weights v3 (the rows of the weights before: git log of this file).
constexpr Golden kGolden[] = {
    {"none", "-", 0.0, 0.5881517253397263, 0.4834957813026651, 0.0, 0.0, 0},
    {"none", "-", 0.4, 0.5881517253397263, 0.4834957813026651, 0.0, 0.0, 0},
    {"late", "none", 0.0, 0.9550204967934568, 0.8926820203605931, 0.0, 0.012789333333333333, 0},
    {"late", "none", 0.4, 0.6429327446521693, 0.28330359655824044, 0.7582626490687211,
     0.012789333333333333, 0},
    {"late", "pcm", 0.0, 0.9550204967934568, 0.8745971678822231, 0.06488802867185547,
     0.012789333333333333, 0},
    {"late", "pcm", 0.4, 0.9550204967934568, 0.8745971678822231, 0.049273313366323984,
     0.012789333333333333, 0},
    {"early", "none", 0.0, 0.724584691886443, 0.515112065624178, 0.0, 20.00202666666667, 0},
    {"early", "none", 0.4, 0.5750092514340366, 0.19839365525956415, 0.7582626490687211, 19.993792,
     0},
    {"early", "pcm", 0.0, 0.7536502989024239, 0.4987294306029963, 0.06488802867185547,
     20.000234666666667, 0},
    {"early", "pcm", 0.4, 0.7383883283004161, 0.48775553214936207, 0.049273313366323984, 20.003904,
     0},
};

// `codiff run` on the small fixed scene (intersection, seed 3, ticks 0, 5, 10, 2 threads; the
// ticks below `frames`) with `options`; its report, or null (with a failure) when it did not
// exit 0.
nlohmann::json RunSmallScene(const std::string& name, const std::vector<std::string>& options,
                             const char* frames = "15") {
  const std::string out = testing_cli::TempIn("codiff_run_small_scene_test", name);
  std::vector<std::string> command{testing_cli::Codiff(),
                                   "run",
                                   testing_cli::kScenarios + "/intersection.yaml",
                                   "--seed",
                                   "3",
                                   "--frames",
                                   frames,
                                   "--scan-every",
                                   "5",
                                   "--threads",
                                   "2",
                                   "--out",
                                   out};
  command.insert(command.end(), options.begin(), options.end());
  const ProcessResult r = RunProcess(command);
  if (r.exit_code != 0) {
    ADD_FAILURE() << "codiff run exited " << r.exit_code << ": " << r.output;
    return nullptr;
  }
  return nlohmann::json::parse(ReadFileOrThrow(out + ".json"));
}

TEST(CodiffRunGolden, TheSmallFixedSceneGivesTheRecordedApPerCell) {
  const std::string source = CODIFF_SOURCE_DIR;
  const nlohmann::json report = RunSmallScene(
      "golden", {"--weights", source + "/models/pointpillars_cpu.pt", "--early-weights",
                 source + "/models/pointpillars_early.pt", "--noise", "0,0.4", "--methods",
                 "none,late,early", "--aligners", "none,pcm"});
  ASSERT_FALSE(report.is_null());
  int found = 0;
  for (const Golden& g : kGolden) {
    for (const nlohmann::json& row : report["rows"]) {
      if (row["method"] != g.method || row["aligner"] != g.aligner || row["noise"] != g.noise) {
        continue;
      }
      ++found;
      // The same program on the same inputs: equal up to the last bits a reordered float sum
      // could change. On another CPU (Embree's and Ceres' vector kernels round differently) a
      // ray grazing an edge may hit or miss: early's messages of ~20 Mbit = 300 000 points of 64
      // bit move by a point or two (1e-5 relative), PCM's solved poses by micrometres.
      SCOPED_TRACE(std::string(g.method) + "/" + g.aligner + " @ " + std::to_string(g.noise));
      EXPECT_NEAR(row["ap50"].get<double>(), g.ap50, 1e-9);
      EXPECT_NEAR(row["ap70"].get<double>(), g.ap70, 1e-9);
      EXPECT_EQ(row["ground_truth"].get<int>(), 98);
      EXPECT_NEAR(row["pose_error_after_m"].get<double>(), g.pose_error_after_m, 1e-6);
      EXPECT_NEAR(row["mbit_per_message"].get<double>(), g.mbit_per_message,
                  1e-5 * g.mbit_per_message + 1e-9);
      const nlohmann::json& defence = row["defence"];
      EXPECT_EQ(defence["honest_messages"].get<int>(), g.method == std::string("none") ? 0 : 6);
      EXPECT_EQ(defence["honest_rejected"].get<int>(), 0);
      EXPECT_EQ(defence["honest_boxes_dropped"].get<int>(), g.honest_boxes_dropped);
    }
  }
  EXPECT_EQ(found, static_cast<int>(std::size(kGolden)));

  // By occlusion: the buckets of the ego's own points split the 98 boxes, and of the boxes the
  // ego put no point on (only its partners see them) the ego alone finds none (a box needs
  // points under it), while late fusion with true poses finds them as the partner finds its
  // own boxes (above half of them at IoU 0.5).
  const auto occluded_ap50 = [&report](const char* method, const char* aligner, double noise) {
    for (const nlohmann::json& row : report["rows"]) {
      if (row["method"] != method || row["aligner"] != aligner || row["noise"] != noise) continue;
      int boxes = 0;
      double ap = -1;
      for (const nlohmann::json& b : row["by_occlusion"]) {
        if (b["iou"] != 0.5) continue;
        boxes += b["ground_truth"].get<int>();
        if (b["bucket"] == "ego:0") ap = b["ap"];
      }
      EXPECT_EQ(boxes, 98) << method;
      if (ap < 0) ADD_FAILURE() << method << ": no ego:0 bucket at IoU 0.5";
      return ap;
    }
    ADD_FAILURE() << "no row " << method << "/" << aligner << " @ " << noise;
    return -1.0;
  };
  EXPECT_LT(occluded_ap50("none", "-", 0.0), 0.05);
  EXPECT_GT(occluded_ap50("late", "none", 0.0), 0.5);
}

// Every method of the registry on the same small scene, with the shipped weights: under σ 0.4
// the calibrated late fusion scores above the uncalibrated one, and every method's boxes lie in
// the ego's LiDAR frame L (the frame the ground truth is in): the matched boxes' median offset
// from the truth is below what a frame mistake leaves — the sensor's mounting height (≥ 1.5 m)
// in z, a head cell (0.8 m) in x and y. In x and y the bound is 0.6 m, not half a cell: with
// aligner none at σ 0.4 m per agent, a sender's relative pose is off by σ √2 ≈ 0.57 m per axis,
// and a method that trusts the senders' maps (CoAlign's max) moves its boxes with them on a scene
// this small.
TEST(CodiffRunFrames, CalibrationHelpsLateFusionAndEveryMethodsBoxesLieInTheEgoFrame) {
  const nlohmann::json report =
      RunSmallScene("frames", {"--noise", "0.4", "--methods",
                               "none,late,early,fcooper,fcooper-mc,attfuse,coalign,v2vnet,v2xvit",
                               "--aligners", "none,pcm"});
  ASSERT_FALSE(report.is_null());
  double late_none = -1, late_pcm = -1;
  std::map<std::string, double> fcooper, fcooper_mc;  // AP@0.5 by aligner
  std::set<std::string> methods;
  for (const nlohmann::json& row : report["rows"]) {
    const std::string method = row["method"], aligner = row["aligner"];
    SCOPED_TRACE(method + "/" + aligner);
    methods.insert(method);
    if (method == "late") (aligner == "pcm" ? late_pcm : late_none) = row["ap50"];
    if (method == "fcooper") fcooper[aligner] = row["ap50"];
    if (method == "fcooper-mc") fcooper_mc[aligner] = row["ap50"];
    const nlohmann::json& offset = row["box_offset_m"];
    ASSERT_GE(offset["matched"].get<int>(), 20);
    EXPECT_LT(std::abs(offset["median_z"].get<double>()), 0.5);
    EXPECT_LT(std::abs(offset["median_x"].get<double>()), 0.6);
    EXPECT_LT(std::abs(offset["median_y"].get<double>()), 0.6);
  }
  EXPECT_EQ(methods.size(), 9u);
  EXPECT_GT(late_pcm, late_none + 0.05);
  // Without delay there is nothing to compensate: fcooper-mc is fcooper on the same weights.
  EXPECT_EQ(fcooper_mc.size(), 2u);
  EXPECT_EQ(fcooper_mc, fcooper);
}

// Where a sender encodes its map (CooperativeConfig::feature_frame). A map's channels hold the
// box offsets and headings the 1×1 heads decode, in the axes the map was encoded in; a warp
// moves the cells, not what they say. Encoded in the sender's own frame, a box only the sender
// sees decodes with the sender's heading, off by the agents' relative yaw (135° for this scene's
// far partner), and cannot overlap its truth by half; encoded in the ego's frame (OpenCOOD's
// proj_first) it decodes in the ego's axes. With true poses, no delay and the shipped weights.
TEST(CodiffRunFeatureFrame, MapsEncodedInTheEgosFrameFindWhatOnlyPartnersSee) {
  std::map<std::string, std::map<std::string, std::pair<double, double>>> ap;  // frame, method
  for (const std::string frame : {"ego", "sender"}) {
    const nlohmann::json report = RunSmallScene(
        "frame_" + frame, {"--noise", "0", "--methods", "none,fcooper,attfuse,coalign",
                           "--aligners", "none", "--feature-frame", frame});
    ASSERT_FALSE(report.is_null());
    EXPECT_EQ(report["configuration"].value("feature_frame", ""), frame);
    for (const nlohmann::json& row : report["rows"]) {
      double occluded = -1;
      for (const nlohmann::json& b : row["by_occlusion"]) {
        if (b["iou"] == 0.5 && b["bucket"] == "ego:0") occluded = b["ap"];
      }
      ap[frame][row["method"]] = {row["ap50"], occluded};
    }
  }
  EXPECT_LT(ap["sender"]["fcooper"].second, 0.05);
  for (const char* method : {"fcooper", "attfuse", "coalign"}) {
    SCOPED_TRACE(method);
    EXPECT_GT(ap["ego"][method].first, ap["sender"][method].first);
    EXPECT_GT(ap["ego"][method].second, ap["sender"][method].second);
  }
}

// CoDiff's base over the observing agents trusts a sender's observation mask only where an
// aligner confirmed its pose (fusion::PlacedMap::pose_confirmed). Without an aligner no sender
// is confirmed: each joins every cell it reaches and leaves no one out, and the ego, the only
// observer left, is never left out either, so the base is plain AttFuse, box for box. With PCM
// at σ 0 the senders are confirmed and the base differs.
TEST(CodiffRunObservedBase, WithoutAnAlignerTheObservedBaseIsPlainAttFuse) {
  std::map<std::string, std::map<std::string, double>> ap50;  // base, aligner
  for (const std::string base : {"observed", "all"}) {
    const nlohmann::json report =
        RunSmallScene("base_" + base, {"--noise", "0", "--methods", "none,codiff-base",
                                       "--aligners", "none,pcm", "--tcm-base", base});
    ASSERT_FALSE(report.is_null());
    for (const nlohmann::json& row : report["rows"]) {
      if (row["method"] == "codiff-base") ap50[base][row["aligner"]] = row["ap50"];
    }
  }
  ASSERT_EQ(ap50["observed"].size(), 2u);
  EXPECT_NEAR(ap50["observed"]["none"], ap50["all"]["none"], 1e-9);  // as the golden cells
  EXPECT_GT(std::abs(ap50["observed"]["pcm"] - ap50["all"]["pcm"]), 1e-3);
}

// The link model (channel.link_mbps, `--link`): a message's age is its delay plus its size over
// the bandwidth, in whole frames, and a sender sends one at a time. At 1000 Mbit/s every
// message of this scene takes under a frame (a 20 Mbit sweep 20 ms): every cell is the run
// without a link. At 100 Mbit/s the boxes (~0.01 Mbit, 0.1 ms) still arrive after the delay's
// one frame, while a sweep (~20 Mbit, 200 ms on the air) is floor((100 + 200) / 100) = 3 frames
// old, plus up to P − 1 frames' wait for the sender's next send, P = ceil(the largest sweep's
// air time / 100 ms) <= 3 for this scene's sensors (at most 128 x 1800 points of 128 bits).
TEST(CodiffRunLink, AFastLinkChangesNothingAndASlowOneAgesWhatSendsMost) {
  const std::vector<std::string> options{
      "--noise", "0", "--delay", "100", "--methods", "none,late,early", "--aligners", "none"};
  auto with = [&](const char* mbps) {
    std::vector<std::string> o = options;
    o.insert(o.end(), {"--link", mbps});
    return o;
  };
  const nlohmann::json none = RunSmallScene("link_none", options);
  const nlohmann::json fast = RunSmallScene("link_fast", with("1000"));
  const nlohmann::json slow = RunSmallScene("link_slow", with("100"));
  ASSERT_FALSE(none.is_null() || fast.is_null() || slow.is_null());
  EXPECT_EQ(slow["configuration"]["channel.link_mbps"], "100");
  std::map<std::string, nlohmann::json> by_method[3];
  for (int i = 0; i < 3; ++i) {
    for (const nlohmann::json& row : (i == 0 ? none : i == 1 ? fast : slow)["rows"]) {
      by_method[i][row["method"].get<std::string>()] = row;
    }
  }
  for (const char* method : {"none", "late", "early"}) {
    SCOPED_TRACE(method);
    EXPECT_EQ(by_method[1][method]["ap50"], by_method[0][method]["ap50"]);
    EXPECT_EQ(by_method[1][method]["ap70"], by_method[0][method]["ap70"]);
    EXPECT_EQ(by_method[1][method]["age_ms"], by_method[0][method]["age_ms"]);
  }
  EXPECT_EQ(by_method[0]["late"]["age_ms"].get<double>(), 100.0);
  EXPECT_EQ(by_method[2]["late"]["ap50"], by_method[0]["late"]["ap50"]);
  EXPECT_EQ(by_method[2]["late"]["age_ms"].get<double>(), 100.0);
  const double early_age = by_method[2]["early"]["age_ms"];
  EXPECT_GE(early_age, 300.0);
  EXPECT_LE(early_age, 500.0);
  EXPECT_GT(by_method[2]["early"]["mbit_per_message"].get<double>(), 10.0);
  // Each row counts the defence's verdicts on the messages its own group received: every
  // message let in is fused, so the honest messages minus the refused are the fused ones. At
  // 50 Mbit/s a sweep is 400 ms on the air, and the first arrives too late for tick 5: early
  // fuses 3 messages where late fuses 4.
  const nlohmann::json slower = RunSmallScene("link_slower", with("50"));
  ASSERT_FALSE(slower.is_null());
  std::map<std::string, int> received;
  for (const nlohmann::json& row : slower["rows"]) {
    const std::string method = row["method"];
    if (method == "none") continue;
    SCOPED_TRACE(method);
    const nlohmann::json& d = row["defence"];
    received[method] = d["honest_messages"].get<int>() - d["honest_rejected"].get<int>();
    EXPECT_NEAR(received[method],
                row["messages_per_frame"].get<double>() * slower["frames"].get<double>(), 1e-9);
  }
  EXPECT_EQ(received.at("early"), 3);
  EXPECT_EQ(received.at("late"), 4);
  // At 1 Mbit/s an 88.5 Mbit map is 88 s on the air: no message would arrive in 15 frames.
  const ProcessResult slow_maps =
      RunProcess({testing_cli::Codiff(), "run", testing_cli::kScenarios + "/intersection.yaml",
                  "--frames", "15", "--methods", "none,late,fcooper", "--link", "1"});
  EXPECT_EQ(slow_maps.exit_code, 1);
  EXPECT_NE(slow_maps.output.find("--link: at 1 Mbit/s a message can be"), std::string::npos)
      << slow_maps.output;
}

// The defence judges a delayed message against the ego's sweep of the tick the message was
// captured at. With true poses (σ 0) a message of tick c that arrives 500 ms (5 frames) late is
// then judged exactly as the same message arriving at once at tick c: a run evaluating ticks 5
// and 10 with 500 ms delay receives the messages of ticks 0 and 5, which a run evaluating ticks
// 0 and 5 without delay receives on time, and both count the same refusals and dropped boxes.
// Against the ego's sweep of the arrival tick the vehicles that moved in the 500 ms would stand
// on road the ego sees free (the runner before this check dropped 8 honest boxes, not 1, and
// refused a message).
TEST(CodiffRunDefence, ADelayedMessageIsJudgedAgainstTheSweepOfItsCaptureTick) {
  const std::vector<std::string> options{"--noise",   "0",          "--methods",
                                         "none,late", "--aligners", "none,pcm"};
  auto with = [&](const char* delay) {
    std::vector<std::string> o = options;
    o.insert(o.end(), {"--delay", delay});
    return o;
  };
  const nlohmann::json on_time = RunSmallScene("defence_on_time", with("0"), "10");
  const nlohmann::json late = RunSmallScene("defence_late", with("500"));
  ASSERT_FALSE(on_time.is_null() || late.is_null());
  int compared = 0;
  for (const nlohmann::json& a : on_time["rows"]) {
    if (a["method"] != "late") continue;
    for (const nlohmann::json& b : late["rows"]) {
      if (b["method"] != "late" || b["aligner"] != a["aligner"]) continue;
      SCOPED_TRACE(a["aligner"].get<std::string>());
      ++compared;
      EXPECT_EQ(b["age_ms"].get<double>(), 500.0);
      EXPECT_EQ(b["defence"]["honest_messages"], a["defence"]["honest_messages"]);
      EXPECT_EQ(b["defence"]["honest_messages"].get<int>(), 4);  // 2 senders x 2 ticks
      EXPECT_EQ(b["defence"]["honest_rejected"], a["defence"]["honest_rejected"]);
      EXPECT_EQ(b["defence"]["honest_boxes_dropped"], a["defence"]["honest_boxes_dropped"]);
      // The same calibrations: against the ego's boxes and pose of the capture tick.
      EXPECT_NEAR(b["pose_error_after_m"].get<double>(), a["pose_error_after_m"].get<double>(),
                  1e-9);
    }
  }
  EXPECT_EQ(compared, 2);
}

// A replayer that resends 1 s old content stamped as current is taken at its word: the ego
// calibrates and judges it at the tick its stamp names, now, as `--calibrate-at arrival` does
// with every message (the honest senders, 100 ms late, are calibrated at their capture tick in
// one run and at arrival in the other; only the replay must come out the same). Only the
// simulator knows the content's real age: the runner once read it and judged the replay against
// the ego's sweep of a second ago, where it fits (0 of 2 replays refused and 2 boxes dropped,
// against 2 and 9 at arrival).
TEST(CodiffRunDefence, AReplayStampedCurrentIsJudgedAtItsStampNotItsTrueAge) {
  auto run = [](const char* name, const char* calibrate_at) {
    return RunSmallScene(
        name,
        {"--noise", "0.2", "--delay", "100", "--methods", "none,late", "--aligners", "pcm",
         "--attack", "{agents: [1], kind: replay, age_ms: 1000, stamp: current}", "--calibrate-at",
         calibrate_at},
        "20");
  };
  const nlohmann::json capture = run("replay_capture", "capture");
  const nlohmann::json arrival = run("replay_arrival", "arrival");
  ASSERT_FALSE(capture.is_null() || arrival.is_null());
  int compared = 0;
  for (const nlohmann::json& a : capture["rows"]) {
    if (a["method"] != "late") continue;
    for (const nlohmann::json& b : arrival["rows"]) {
      if (b["method"] != "late") continue;
      ++compared;
      const nlohmann::json &da = a["defence"], &db = b["defence"];
      EXPECT_EQ(da["attacked_messages"].get<int>(), 2);  // ticks 10 and 15
      for (const char* field : {"attacked_messages", "attacked_rejected", "attacked_boxes_dropped",
                                "attacked_calibrations_refuted", "attacked_reasons"}) {
        EXPECT_EQ(da[field], db[field]) << field;
      }
    }
  }
  EXPECT_EQ(compared, 1);
}

// codiff-latent alone: its senders' maps arrive as the codec's latent (1/32 of the map), and
// the TCM's sampling settings and fallback count are those of its weights.
TEST(CodiffRunLatent, CodiffLatentAloneSendsLatentsAndTakesTheSamplingSettings) {
  const nlohmann::json report =
      RunSmallScene("latent_alone", {"--noise", "0", "--methods", "none,codiff-latent",
                                     "--aligners", "none", "--tcm-steps", "1"});
  ASSERT_FALSE(report.is_null());
  EXPECT_EQ(report["configuration"]["tcm_fallbacks"], "0");
  EXPECT_NE(report["configuration"]["tcm_sampling"].get<std::string>().find("1 step"),
            std::string::npos);
  bool found = false;
  for (const nlohmann::json& row : report["rows"]) {
    if (row["method"] != "codiff-latent") continue;
    found = true;
    // 6 of 192 channels, and the sender's observation mask: a bit for each of 120 x 120 cells.
    EXPECT_NEAR(row["mbit_per_message"].get<double>(), 88.4736 / 32 + 0.0144, 1e-4);
  }
  EXPECT_TRUE(found);
}

}  // namespace
}  // namespace codiff
