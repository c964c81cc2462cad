#pragma once
// The online cooperative pipeline, one tick at a time (issue: SUMO -> LiDAR -> detector per agent
// -> channel -> aligner -> fusion -> evaluator, no disk):
//
//   CooperativeRunner runner(detector, scenario, config);
//   while (auto frame = source.Next()) runner.Process(std::move(*frame));
//   CooperativeReport report = runner.Report(source);  // AP per method x aligner x noise level
//
// Each tick every agent detects once on its own sweep; then, for each noise level, the ego
// receives the others' messages through the channel (pose noise, delay, loss, range, attackers),
// refuses invalid, stale and replayed ones (pipeline/cooperative/defence.h), calibrates the
// others' poses with each aligner, screens their boxes and points against its own free space
// and fuses with each method. Ground truth is at the current tick, in the ego's true LiDAR
// frame, inside the detector's grid.

#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "pipeline/calib/aligner.h"
#include "pipeline/calib/se2.h"
#include "pipeline/cooperative/attacks.h"
#include "pipeline/cooperative/defence.h"
#include "pipeline/cooperative/free_space.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/cooperative/tally.h"
#include "pipeline/detector/detector.h"
#include "pipeline/evaluator.h"
#include "pipeline/frames.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/messages.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

struct CooperativeConfig {
  std::vector<std::string> methods{"none", "late", "early"};  ///< pipeline/cooperative/methods.h
  std::vector<calib::AlignerKind> aligners{calib::AlignerKind::kNone, calib::AlignerKind::kPcm};
  std::vector<double> noise_levels{0.0, 0.2,
                                   0.4};  ///< σt (m) = σr (degrees), as the paper's tables
  int ego = 0;                            ///< agent id of the ego
  int early_max_pillars =
      48000;  ///< pillar cap of the union when the single-sweep detector runs it
  calib::CalibrationConfig calibration;
  DefenceConfig defence;  ///< against faulty and adversarial senders (policy off: none)
  /// When a delayed message is calibrated (calib::CalibrateAt).
  calib::CalibrateAt calibrate_at = calib::CalibrateAt::kCapture;
  /// The frame a sender encodes its feature map in. ego (OpenCOOD's proj_first): it moves its
  /// sweep into the ego's frame of the capture tick, as it believes it from its own noisy pose
  /// and the pose the ego broadcast, before its encoder runs; the ego then warps only by what
  /// calibration and its own motion since capture change. sender: the map of its own frame,
  /// warped by the whole relative pose. A map's channels hold the box offsets and headings its
  /// 1×1 heads decode in the axes the map was encoded in; a warp rotates where a cell is, not
  /// what it says, so with "sender" whatever only a partner sees decodes with the partner's
  /// heading and sub-cell offsets (docs/cooperative.md measures it).
  FeatureFrame feature_frame = FeatureFrame::kEgo;
  /// @throws codiff::Error naming the field.
  void Validate(const std::string& source) const;
};

struct CooperativeRow {
  CellKey cell;                 ///< the tally's cell it reports
  std::string method, aligner;  ///< as printed: the aligner "-" for ego-only
  double noise = 0.0;
  std::optional<double> ap30, ap50, ap70;  ///< none without ground truth (evaluator.h)
  /// Why the cell failed (CellTally::failure), "" if it ran: a failed cell has no AP and is in
  /// no comparison or standing.
  std::string failure;
  std::int64_t ground_truth = 0;
  double median_before_m = 0, median_after_m = 0, median_before_deg = 0, median_after_deg = 0;
  double fallback_rate = 0, calibrate_ms = 0;
  std::map<std::string, int> fallback_reasons;
  DefenceStats defence;  ///< messages used and refused (the same for every method)
  double fuse_ms = 0;    ///< the ego's fusion work per frame: placing, fusing, the heads, NMS
  double mbit_per_message = 0;    ///< mean size of a fused message (methods.h: what counts)
  double age_ms = 0;              ///< mean age of a fused message on arrival: delay + link, frames
  double messages_per_frame = 0;  ///< messages fused per ego-frame
  BoxErrors box_errors;           ///< of the output boxes at IoU 0.5, in the ego's L
  ApInterval ap50_interval, ap70_interval;  ///< episode bootstrap (with >= 2 episodes)
  /// Each episode's own AP (with >= 2 episodes), in the order the run met them: a pooled AP
  /// can hide one seed that differs from the rest.
  struct EpisodeAp {
    std::string episode;  ///< as frames name it (EpisodeOf): the seed for codiff run
    std::optional<double> ap50, ap70, partner_ap50;  ///< partner_ap50: the "ego:0" bucket's
    std::int64_t ground_truth = 0;
  };
  std::vector<EpisodeAp> by_episode;
  /// AP per distance bucket from the ego (EvalOptions::distance_edges) at IoU 0.3, 0.5, 0.7.
  std::vector<ApRow> by_distance;
  /// AP per occlusion bucket (EvalOptions::ego_point_edges: the points the ego's own sweep put
  /// on the object; "ego:0" is what only its partners see) at IoU 0.3, 0.5, 0.7.
  std::vector<ApRow> by_occlusion;
};

/// One cell's AP minus another's on the same frames, with episode-bootstrap 95 % intervals.
struct CooperativeComparison {
  std::string cell, baseline;  ///< "method/aligner @ noise"
  ApInterval ap50, ap70;
  /// AP@0.5 on what only the ego's partners see (the "ego:0" bucket), paired the same way: no
  /// value when the frames' ground truth has no such box.
  ApInterval partner_ap50;
};

/// Where a cell stands among all cells at its noise level, at each IoU: its AP minus the leader's
/// (the best other cell's), or, for the leader, minus the runner-up's; same frames, intervals.
struct CooperativeStanding {
  std::string cell;
  std::string rival50, rival70;  ///< "method/aligner @ noise" it is compared with
  ApInterval ap50, ap70;         ///< cell − rival
  bool leads50 = false, leads70 = false;
};

/// "first" (it leads and the interval excludes 0), "tied first" (the interval holds 0), "behind".
const char* StandingVerdict(bool leads, const ApInterval& difference);

struct CooperativeReport {
  std::string source;  ///< scenario, seed, channel: printed beside the numbers
  /// The effective configuration, written into the JSON: the runner's methods, aligners, noise
  /// levels, channel, calibration and defence settings, then what the caller adds (weights,
  /// seeds, frames).
  std::vector<std::pair<std::string, std::string>> settings;
  std::int64_t frames = 0;
  int episodes = 1;
  std::vector<CooperativeRow> rows;
  /// Every fusion cell against ego-only at its noise level, early against late with the same
  /// aligner and noise, and every cell at a noise level > 0 against itself at noise 0.
  std::vector<CooperativeComparison> comparisons;
  /// Every cell against the leader of its noise level (with >= 2 episodes).
  std::vector<CooperativeStanding> standings;
  std::string Table() const;
  std::string Json() const;
};

/// AP per cell over the tally's frames (inside `options.range`), with episode-bootstrap intervals
/// and comparisons when it holds >= 2 episodes; `settings` go into the report's JSON.
CooperativeReport MakeCooperativeReport(const CooperativeTally& tally, const EvalOptions& options,
                                        const std::string& source,
                                        std::vector<std::pair<std::string, std::string>> settings);

class CooperativeRunner {
 public:
  /// `early`: the detector early fusion runs on the merged sweeps (weights trained on fused
  /// clouds, with their own pillar budget); null: `detector` with config.early_max_pillars.
  /// Both must outlive the runner.
  /// `feature`: weights fine-tuned for a feature method (`codiff train fusion`), by method; a
  /// method without uses `detector` as it is (zero-shot). Each must have been trained for its
  /// method (DetectorConfig::trained_for) or for a single agent; a method with learnt fusion
  /// layers (MethodInfo::learnt) needs weights trained for it.
  CooperativeRunner(const Detector& detector, const sim::Scenario& scenario,
                    const CooperativeConfig& config, const Detector* early = nullptr,
                    std::map<std::string, const Detector*> feature = {});
  /// Starts an episode (another seed): what follows shares no history with what came before,
  /// and its frames are named "EPISODE:TICK" so that the report can bootstrap over episodes.
  void BeginEpisode(const std::string& episode);
  /// One tick; a history-only frame is perceived and kept for later delayed messages, not
  /// evaluated.
  void Process(CooperativeFrame frame);
  CooperativeReport Report(const std::string& source) const;
  /// What the run has accumulated so far (the report's input).
  const CooperativeTally& tally() const { return tally_; }
  /// The runner's configuration as (key, value) pairs, as its report's JSON states them.
  std::vector<std::pair<std::string, std::string>> Settings() const;
  /// Ticks before each evaluated one whose frames the runner needs (the channel's oldest message,
  /// and one more for late-mc's and fcooper-mc's previous message): SimulatedFrames'
  /// history_ticks.
  int HistoryTicks() const;
  /// The range the report evaluates in: the detector's grid.
  EvalOptions ReportOptions() const;
  /// The detector's configuration: its grid, and the NMS every method's boxes go through.
  const DetectorConfig& DetectorSettings() const;

  // One tick as the ego receives it, held for a caller that fuses on request (the Python
  // module's Channel and codiff.fuse):
  //
  //   runner.HoldTicks();
  //   runner.Process(frame);                       // perceives and receives; fuses nothing
  //   HeldReception rx = runner.Held(0);           // the messages let in at noise level 0
  //   auto boxes = runner.FuseHeld("late", calib::AlignerKind::kPcm, 0, {1, 2});
  //
  // FuseHeld calibrates, places (the defence's second stage) and fuses exactly as Process does
  // for codiff run, so the same frames give the same boxes.

  /// From now on Process keeps the last evaluated tick as received at each noise level and
  /// neither fuses nor scores it (the report stays empty). Call before the first Process.
  /// @throws codiff::Error when the config's methods would receive different messages (a link
  /// model with methods whose messages weigh differently).
  void HoldTicks();
  /// One message the ego let in at the held tick, before calibration: what a receiver has.
  struct HeldMessage {
    int sender = 0;
    bool infrastructure = false;               ///< a roadside unit
    sim::PlanarPose received;                  ///< X_W_Lj as received (noisy), never the true pose
    double age_s = 0.0;                        ///< now minus the time the message says it is from
    std::vector<Detection> boxes;              ///< as sent (attacks applied), in its Lj
    const lidar::PointCloud* cloud = nullptr;  ///< the sweep it carries, in its Lj; valid while
                                               ///< the tick is held
  };
  struct HeldReception {
    std::string frame;  ///< "EPISODE:TICK" (or "TICK"), as scores name it
    std::int64_t tick = 0;
    sim::PlanarPose ego_pose;  ///< the ego's believed pose
    std::vector<HeldMessage> messages;
    std::vector<std::pair<int, std::string>> refused;  ///< (sender, why) at entry
    std::vector<GtBox> truth;  ///< what codiff run scores against (not the receiver's)
  };
  /// The held tick at noise level `noise_index`. @throws codiff::Error before any tick is held.
  HeldReception Held(int noise_index) const;
  /// Where the ego places each held message with `aligner`, as FusionInput's senders (placed
  /// ones) and (sender, why) for those the defence refuses. Calibrates once per tick and aligner.
  std::vector<FusionInput::Sender> HeldPlacement(
      calib::AlignerKind aligner, int noise_index,
      std::vector<std::pair<int, std::string>>* refused = nullptr);
  /// `method`'s boxes at the held tick over the held messages of `senders` (ids), calibrated
  /// with `aligner`: what Process would score, the ego's own body dropped.
  /// @throws codiff::Error for a method, aligner or sender the held tick does not have.
  std::vector<Detection> FuseHeld(const std::string& method, calib::AlignerKind aligner,
                                  int noise_index, const std::vector<int>& senders);

 private:
  /// What the ego knows of the current tick, whatever the noise level.
  struct Tick {
    const AgentFrame* ego = nullptr;
    const std::vector<Detection>* ego_boxes = nullptr;                    ///< in its L
    const std::map<std::string, fusion::FeatureMap>* ego_maps = nullptr;  ///< by feature method
    std::vector<GtBox> truth;          ///< at t, in the ego's true L
    std::optional<Box3d> own_vehicle;  ///< the ego's body in L (none for an RSU)
  };
  /// One received message, from what it carried to where the ego places it.
  struct Sender {
    const Message* message = nullptr;
    MessageContent content;                          ///< boxes and sweep, as sent
    std::map<std::string, fusion::FeatureMap> maps;  ///< by feature method, as sent
    /// X_M_s: the sender's LiDAR frame seen from the frame its maps were encoded in (identity
    /// for feature_frame "sender"; the ego's believed frame at capture for "ego").
    calib::Pose2d map_from_sender;
    calib::AgentCalibration calibration;  ///< by the current aligner, carried to now
    /// Where the defence judges it (pipeline/cooperative/defence.h): the tick the current
    /// aligner calibrated it at (its capture tick, or now), the ego's believed pose of that tick
    /// and the calibration in that tick's frame, before it is carried to now. The ego's sweep
    /// of the same tick shows the road the message describes; today's would refute every
    /// vehicle that has since moved.
    struct Evidence {
      std::int64_t tick = 0;
      sim::PlanarPose ego_pose;
      calib::AgentCalibration calibration;
    } evidence;
    /// The pose to place it with and what is kept, or why it is refused; none before Place.
    std::optional<Verdict> placement;
    bool attacked() const { return message->transmission.attack.has_value(); }
    bool placed() const { return placement && placement->reason.empty(); }
  };
  /// Methods that receive the same messages. Without a link model on the channel one group
  /// holds every method; with one, a message's age depends on its size, so the methods are
  /// grouped by what their messages weigh: boxes, points, each size of feature map.
  struct LinkGroup {
    std::string name;                          ///< "all", "boxes", "points" or "features N" (bits)
    std::vector<std::string> methods;          ///< config order; ego-only goes with the first group
    MessageKind kind = MessageKind::kNothing;  ///< kNothing: "all"
    double max_bits = 0;  ///< the largest message of any agent (a feature group's: every map)
    std::vector<std::string> FeatureMethods() const;  ///< of the runner's, in the group
  };
  /// One noise level of the current tick, as one link group receives it.
  struct Level {
    int noise_index = 0;  ///< into config_.noise_levels
    double noise = 0;
    PoseNoise pose_noise;  ///< the channel's stated noise at this level (defence.h)
    const Tick* tick = nullptr;
    const LinkGroup* group = nullptr;
    std::vector<Message> messages;  ///< [0]: the ego's own
    sim::PlanarPose ego_pose;       ///< believed
    /// The ego's believed and true poses at each tick a delayed sender captured its message.
    std::map<std::int64_t, std::pair<sim::PlanarPose, sim::PlanarPose>> ego_then;
    std::vector<Sender> senders;  ///< delivered and past the defence's first stage
    struct Refusal {
      int sender = 0;
      bool attacked = false;
      std::string reason;
    };
    std::vector<Refusal> refused;  ///< at entry

    Level() = default;
    Level(Level&&) = default;  // senders point into `messages`: moving keeps the buffer
    Level& operator=(Level&&) = default;
    Level(const Level&) = delete;
    Level& operator=(const Level&) = delete;
  };

  // The stages of one tick, in order (runner.cpp).
  void Perceive(const CooperativeFrame& frame);
  void Forget();
  Tick PrepareTick() const;
  void RunLevel(int noise_index, const Tick& tick);
  Level Receive(int noise_index, const Tick& tick, const LinkGroup& group);
  sim::MessageSize SizeOf(const LinkGroup& group, int sender) const;
  /// `config`, once it passed CooperativeConfig::Validate (@throws codiff::Error otherwise).
  static const CooperativeConfig& Validated(const CooperativeConfig& config);
  /// The groups of `config`'s methods (validated) that receive together (LinkGroup).
  static std::vector<LinkGroup> LinkGroupsOf(const Detector& detector,
                                             const std::map<std::string, const Detector*>& feature,
                                             const sim::Scenario& scenario,
                                             const CooperativeConfig& config);
  void EncodeMaps(const Level& level, Sender* sender) const;
  void Calibrate(const calib::Aligner& aligner, Level* level);
  void Place(calib::AlignerKind aligner, Level* level);
  /// The cells of the level's group that receive messages (its methods but ego-only) at
  /// `aligner`: where Calibrate and Place count the group's pose errors and defence.
  std::vector<CellKey> ReceivingCells(calib::AlignerKind aligner, const Level& level) const;
  /// The ego's free space at `tick`, from its sweep then; built when a message first needs it,
  /// kept while the history holds the tick. @throws codiff::Error when the history lacks it.
  const FreeSpaceMap& EgoFreeSpace(std::int64_t tick);
  void Fuse(const MethodInfo& method, calib::AlignerKind aligner, const Level& level);
  /// The method's boxes over the level's placed senders. @throws codiff::Error when a
  /// registered method fails.
  std::vector<Detection> FuseBoxes(const MethodInfo& method, calib::AlignerKind aligner,
                                   const Level& level, CellCost* cost);
  /// The held level of `noise_index`, placed with `aligner` (HoldTicks).
  Level& HeldLevel(calib::AlignerKind aligner, int noise_index);
  std::vector<Detection> FuseLate(const Level& level, bool compensate, CellCost* cost) const;
  std::vector<Detection> Compensated(const Sender& sender) const;
  /// How many frames old the ego takes a message to be: now minus its stamp, what the message
  /// says. Everything the ego decides by age (the tick it calibrates and judges a message at,
  /// box and map motion compensation, V2X-ViT's delay encoding) reads this; a replayer stamping
  /// old content as current is taken at its word. The simulator's true age
  /// (Transmission::delay_frames) only fetches what the message carries and is what `age ms`
  /// reports.
  std::int64_t ClaimedAge(const Message& m) const;
  std::vector<Detection> FuseEarly(const Level& level, CellCost* cost) const;
  /// What a registered method is told of a placed sender (FusionInput::Sender).
  FusionInput::Sender InputOf(const Sender& sender, calib::AlignerKind aligner) const;
  std::vector<Detection> FuseRegistered(const MethodInfo& method, calib::AlignerKind aligner,
                                        const Level& level, CellCost* cost);
  /// A feature method's maps of the placed senders, as the fusion takes them.
  struct PlacedMaps {
    fusion::PlacedMap ego;
    std::vector<fusion::PlacedMap> others;
    std::vector<const Message*> messages;  ///< of `others`, index by index
    std::deque<fusion::FeatureMap> moved;  ///< fcooper-mc's maps, which `others` point into
  };
  void PlaceMaps(const MethodInfo& info, calib::AlignerKind aligner, const Level& level,
                 PlacedMaps* out) const;
  void CountMaps(const std::string& method, const PlacedMaps& placed,
                 const std::vector<std::string>& refused, CellCost* cost);
  std::vector<Detection> FuseFeatures(const MethodInfo& method, calib::AlignerKind aligner,
                                      const Level& level, CellCost* cost);
  fusion::WarpedMaps WarpForRegistered(const MethodInfo& info, calib::AlignerKind aligner,
                                       const Level& level, CellCost* cost);
  void CountMessage(const Message& m, double bits, CellCost* cost) const;
  /// The evaluated frame's id: "EPISODE:TICK", or "TICK" outside episodes.
  std::string FrameId() const;
  void Score(const CellKey& cell, const Level& level, const std::vector<Detection>& boxes);

  void CountPoseErrors(const Level& level, const Sender& sender, PoseErrors* errors);
  const Detector& FeatureDetector(const std::string& method) const;
  const std::vector<std::string>& FeatureMethods() const { return feature_methods_; }
  /// Whether `method` fuses what others send (every method but ego-only).
  static bool Receives(const std::string& method);
  bool WantsFeatures() const { return !feature_methods_.empty(); }
  bool WantsMessages() const;  ///< any method that fuses what others send

  const Detector& detector_;
  const Detector* early_;
  std::map<std::string, const Detector*> feature_;
  sim::Scenario scenario_;
  CooperativeConfig config_;
  std::vector<std::string> feature_methods_;  ///< config_.methods that fuse feature maps
  std::map<calib::AlignerKind, std::unique_ptr<calib::Aligner>> aligners_;
  std::vector<LinkGroup> link_groups_;  ///< before history_capacity_: HistoryTicks reads it
  const std::size_t history_capacity_;  ///< ticks kept: HistoryTicks() + 1
  FrameHistory history_;
  std::string episode_;  ///< "" until BeginEpisode
  std::map<std::int64_t, std::map<int, std::vector<Detection>>> detections_;  ///< tick -> agent
  /// tick -> agent -> feature method -> the map it sent
  std::map<std::int64_t, std::map<int, std::map<std::string, fusion::FeatureMap>>> features_;
  CooperativeTally tally_;
  std::map<std::pair<double, std::string>, MessageGuard> guards_;  ///< per noise, link group
  std::map<std::int64_t, FreeSpaceMap> free_spaces_;               ///< tick -> EgoFreeSpace's maps
  std::set<std::pair<int, std::string>> logged_;  ///< (agent, fallback) already reported
  std::optional<Tick> current_;                   ///< the tick being processed
  /// HoldTicks: the held tick's levels by noise index, received; and the senders as each
  /// aligner placed them.
  bool hold_ = false;
  std::map<int, Level> held_;
  std::map<std::pair<int, calib::AlignerKind>, std::vector<Sender>> held_placed_;
};

}  // namespace codiff::pipeline
