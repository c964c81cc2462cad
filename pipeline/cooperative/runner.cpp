#include "pipeline/cooperative/runner.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <tuple>

#include "lidar/sensor_model.h"
#include "pipeline/cooperative/fusion.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/ground_truth.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/stopwatch.h"

namespace codiff::pipeline {

namespace {

// How a delayed sender's objects moved between its capture and now, in its map's frame M: its
// boxes at capture (`then`, in its L) and compensated to now (`now`, index by index).
std::vector<fusion::ObjectMotion> MotionsInMap(const std::vector<Detection>& then,
                                               const std::vector<Detection>& now,
                                               const calib::Pose2d& map_from_sender) {
  const Eigen::Isometry3d X_M_s = calib::ToPlanarPose(map_from_sender, 0.0).ToIsometry();
  std::vector<fusion::ObjectMotion> motions;
  for (std::size_t i = 0; i < then.size() && i < now.size(); ++i) {
    const Box3d at = TransformDetection(then[i], X_M_s, map_from_sender.theta).box;
    motions.push_back({at, (X_M_s.linear() * (now[i].box.center - then[i].box.center)).head<2>()});
  }
  return motions;
}

calib::AgentMessage ToCalibMessage(int id, const sim::PlanarPose& pose,
                                   const std::vector<Detection>& boxes) {
  calib::AgentMessage m;
  m.agent_id = id;
  m.pose = pose;
  for (const Detection& d : boxes) {
    calib::BoxMeasurement b;
    b.box = d.box;
    b.variance = d.variance;
    b.score = d.score;
    m.boxes.push_back(b);
  }
  return m;
}

// The largest sweep any agent's sensor makes: rings x columns points.
double MaxSweepPoints(const sim::Scenario& scenario) {
  const lidar::SensorModel vehicle = lidar::MakeSensor(scenario.lidar.vehicle, "lidar.vehicle");
  const lidar::SensorModel rsu = lidar::MakeSensor(scenario.lidar.rsu, "lidar.rsu");
  return std::max(static_cast<double>(vehicle.rings()) * vehicle.columns,
                  static_cast<double>(rsu.rings()) * rsu.columns);
}

}  // namespace

std::vector<std::string> CooperativeRunner::LinkGroup::FeatureMethods() const {
  std::vector<std::string> out;
  for (const std::string& m : methods) {
    if (FindCooperativeMethod(m)->message == MessageKind::kFeatures) out.push_back(m);
  }
  return out;
}

const CooperativeConfig& CooperativeRunner::Validated(const CooperativeConfig& config) {
  config.Validate("cooperative config");
  return config;
}

// One group without a link model; with one, a group per weight of message: boxes, points (each
// message its own size), and per size of feature map (every map of a method the same size,
// found by encoding a sweep of one point once).
std::vector<CooperativeRunner::LinkGroup> CooperativeRunner::LinkGroupsOf(
    const Detector& detector, const std::map<std::string, const Detector*>& feature,
    const sim::Scenario& scenario, const CooperativeConfig& config) {
  const LinkGroup all{"all", config.methods};
  if (scenario.channel.link_mbps <= 0) return {all};
  std::vector<LinkGroup> groups;
  const auto join = [&groups](const std::string& name, MessageKind kind, double max_bits,
                              const std::string& method) {
    auto g = std::find_if(groups.begin(), groups.end(),
                          [&](const LinkGroup& x) { return x.name == name; });
    if (g == groups.end()) {
      groups.push_back({name, {}, kind, max_bits});
      g = groups.end() - 1;
    }
    g->methods.push_back(method);
  };
  // A map is as large as the grid whatever the sweep: one point in front of the sensor.
  lidar::PointCloud one;
  one.Add(5.0f, 0.0f, 0.0f, 0.5f, 0, 0.0f, -1);
  const DetectorSample probe = MakeSample(one, 1.8);
  for (const std::string& m : config.methods) {
    const MessageKind kind = FindCooperativeMethod(m)->message;
    if (kind == MessageKind::kBoxes) {
      join("boxes", kind,
           static_cast<double>(kBitsPerBox) * detector.config().postprocess.max_detections, m);
    } else if (kind == MessageKind::kPoints) {
      join("points", kind, static_cast<double>(kBitsPerPoint) * MaxSweepPoints(scenario), m);
    } else if (kind == MessageKind::kFeatures) {
      const auto it = feature.find(m);
      const bool own = it != feature.end() && it->second != nullptr;
      // Without its weights a learnt method is refused by the constructor, with the reason.
      if (!own && FindCooperativeMethod(m)->learnt) continue;
      const Detector& d = own ? *it->second : detector;
      fusion::FeatureMap map = fusion::EncodeAgent(d, probe, fusion::FusesScales(m));
      if (fusion::SendsLatent(m)) map = fusion::LatentMessage(d, map);
      const double bits = static_cast<double>(fusion::MessageBits(m, map));
      if (!(bits > 0)) throw MakeError("cooperative run: no size of '", m, "''s feature map");
      join("features " + std::to_string(static_cast<std::int64_t>(bits)), kind, bits, m);
    }
  }
  if (groups.empty()) return {all};  // ego-only: nothing is sent
  // Ego-only receives nothing: it goes with the first group.
  for (auto m = config.methods.rbegin(); m != config.methods.rend(); ++m) {
    if (!Receives(*m)) groups.front().methods.insert(groups.front().methods.begin(), *m);
  }
  return groups;
}

void CooperativeConfig::Validate(const std::string& source) const {
  auto require = [&](bool ok, const char* field, const std::string& expectation) {
    if (!ok) throw MakeError(source, ": '", field, "': expected ", expectation);
  };
  require(!methods.empty(), "methods", "at least one of " + CooperativeMethodNames());
  for (std::size_t i = 0; i < methods.size(); ++i) {
    require(FindCooperativeMethod(methods[i]) != nullptr, "methods",
            CooperativeMethodNames() + ", got '" + methods[i] + "'");
    require(std::count(methods.begin(), methods.begin() + i, methods[i]) == 0, "methods",
            "each method once, got '" + methods[i] + "' twice");
  }
  require(!aligners.empty(), "aligners",
          "at least one of " + config::EnumChoices<calib::AlignerKind>());
  for (std::size_t i = 0; i < aligners.size(); ++i) {
    require(std::count(aligners.begin(), aligners.begin() + i, aligners[i]) == 0, "aligners",
            std::string("each aligner once, got '") + config::NameOf(aligners[i]) + "' twice");
  }
  require(!noise_levels.empty(), "noise", "at least one level");
  for (std::size_t i = 0; i < noise_levels.size(); ++i) {
    const double n = noise_levels[i];
    require(n >= 0 && n <= 10, "noise", "levels in [0, 10]");
    // Two equal levels would score every frame twice in one cell and take the second's
    // messages for replays of the first's.
    require(std::count(noise_levels.begin(), noise_levels.begin() + i, n) == 0, "noise",
            "each level once, got " + config::FormatDouble(n) + " twice");
  }
  require(early_max_pillars >= 1, "early_max_pillars", ">= 1");
  calibration.Validate(source);
  defence.Validate(source);
}

CooperativeRunner::CooperativeRunner(const Detector& detector, const sim::Scenario& scenario,
                                     const CooperativeConfig& config, const Detector* early,
                                     std::map<std::string, const Detector*> feature)
    : detector_(detector),
      early_(early),
      feature_(std::move(feature)),
      scenario_(scenario),
      config_(Validated(config)),  // before anything below reads it
      link_groups_(LinkGroupsOf(detector_, feature_, scenario_, config_)),
      history_capacity_(static_cast<std::size_t>(HistoryTicks()) + 1),  // needs link_groups_
      history_(history_capacity_) {
  for (const std::string& m : config.methods) {
    const MethodInfo* info = FindCooperativeMethod(m);
    if (info->message == MessageKind::kFeatures) feature_methods_.push_back(m);
    if (info->learnt && feature_.count(m) == 0) {
      throw MakeError("cooperative run: '", m,
                      "' has learnt fusion layers and needs weights trained for it");
    }
  }
  for (const calib::AlignerKind kind : config.aligners) {
    aligners_[kind] = calib::MakeAligner(kind, config.calibration);
  }
  tally_.noise_levels = config.noise_levels;
  for (const auto& [method, weights] : feature_) {
    const MethodInfo* info = FindCooperativeMethod(method);
    if (info == nullptr || info->message != MessageKind::kFeatures || weights == nullptr) {
      throw MakeError("cooperative run: feature weights for '", method,
                      "', which is not a feature-fusion method");
    }
    const std::string& trained_for = weights->config().trained_for;
    if ((trained_for != "single" || info->learnt) && trained_for != info->trained_for()) {
      throw MakeError("cooperative run: weights trained for '", trained_for, "' given for '",
                      method, "'");
    }
  }
}

void CooperativeRunner::BeginEpisode(const std::string& episode) {
  if (!tally_.episodes.insert(episode).second) {
    throw MakeError("cooperative run: episode '", episode, "' began twice");
  }
  episode_ = episode;
  history_ = FrameHistory(history_capacity_);
  detections_.clear();
  features_.clear();
  guards_.clear();  // replay and staleness checks are per episode: ticks restart
  free_spaces_.clear();
}

// One tick, in the order of the paper's Fig. 2: every agent perceives; for each noise level the
// ego receives, then for each aligner calibrates (§3.2, PCM) and places the senders, and each
// method fuses (late: boxes; early: points; §3.3 and the baselines: warp, fuse, heads); every
// output is scored against the ground truth of tick t.
void CooperativeRunner::Process(CooperativeFrame frame) {
  const bool history_only = frame.history_only;
  Perceive(frame);
  history_.Push(std::move(frame));
  Forget();
  if (history_only) return;  // what delayed messages will carry; not evaluated
  current_ = PrepareTick();
  if (hold_) {  // received at each level, kept for FuseHeld; nothing scored
    held_.clear();
    held_placed_.clear();
    for (std::size_t i = 0; i < config_.noise_levels.size(); ++i) {
      const int index = static_cast<int>(i);
      held_.emplace(index, Receive(index, *current_, link_groups_.front()));
    }
    return;
  }
  for (std::size_t i = 0; i < config_.noise_levels.size(); ++i) {
    RunLevel(static_cast<int>(i), *current_);
  }
  ++tally_.frames;
}

// With a link model each group of methods receives its own messages (their ages differ).
void CooperativeRunner::RunLevel(int noise_index, const Tick& tick) {
  for (const LinkGroup& group : link_groups_) {
    Level level = Receive(noise_index, tick, group);
    for (const std::string& method : group.methods) {
      if (!Receives(method)) Score({method, std::nullopt, noise_index}, level, *tick.ego_boxes);
    }
    if (!WantsMessages()) return;
    for (const auto& [kind, aligner] : aligners_) {
      Calibrate(*aligner, &level);
      Place(kind, &level);
      for (const std::string& method : group.methods) {
        if (Receives(method)) Fuse(*FindCooperativeMethod(method), kind, level);
      }
    }
  }
}

// Every agent runs its detector once on its own sweep: its boxes and, for the feature methods,
// the BEV map of its own frame (both reused by delayed messages of later ticks; with
// feature_frame "ego" only the ego's own map is, the senders encode per message in Receive). A
// method with weights of its own encodes with them; the others share the detector's pass.
void CooperativeRunner::Perceive(const CooperativeFrame& frame) {
  auto& detected = detections_[frame.tick];
  for (const AgentFrame& agent : frame.agents) {
    const double height = SensorHeight(agent);
    const bool own_map = config_.feature_frame == FeatureFrame::kSender || agent.id == config_.ego;
    if (!WantsFeatures() || !own_map) {
      detected[agent.id] = detector_.DetectInLidarFrame(agent.cloud, height);
      continue;
    }
    const DetectorSample sample = MakeSample(agent.cloud, height);
    // The shared pass keeps the backbone's scales when a multi-scale method shares it.
    bool shared_scales = false;
    for (const std::string& m : FeatureMethods()) {
      shared_scales |= &FeatureDetector(m) == &detector_ && fusion::FusesScales(m);
    }
    fusion::EncodedAgent encoded = fusion::EncodeAndDetect(detector_, sample, shared_scales);
    GroundToLidar(height, &encoded.boxes);
    detected[agent.id] = std::move(encoded.boxes);
    auto& maps = features_[frame.tick][agent.id];
    // Methods on the same weights (an ablation and its method) share one pass.
    std::map<std::pair<const Detector*, bool>, fusion::FeatureMap> passes;
    for (const std::string& m : FeatureMethods()) {
      const Detector& d = FeatureDetector(m);
      const std::pair<const Detector*, bool> key{&d, fusion::FusesScales(m)};
      if (&d == &detector_) {
        maps[m] = encoded.map;
      } else if (const auto it = passes.find(key); it != passes.end()) {
        maps[m] = it->second;
      } else {
        maps[m] = passes[key] = fusion::EncodeAgent(d, sample, key.second);
      }
    }
  }
}

// What the history no longer holds, no message can refer to.
void CooperativeRunner::Forget() {
  while (!detections_.empty() && history_.At(detections_.begin()->first) == nullptr) {
    detections_.erase(detections_.begin());
  }
  while (!features_.empty() && history_.At(features_.begin()->first) == nullptr) {
    features_.erase(features_.begin());
  }
  while (!free_spaces_.empty() && history_.At(free_spaces_.begin()->first) == nullptr) {
    free_spaces_.erase(free_spaces_.begin());
  }
}

CooperativeRunner::Tick CooperativeRunner::PrepareTick() const {
  const CooperativeFrame& now = history_.Latest();
  Tick tick;
  const std::size_t ego = now.IndexOfAgent(config_.ego, "cooperative run ego");
  tick.ego = &now.agents[ego];
  tick.ego_boxes = &detections_.at(now.tick).at(tick.ego->id);
  static const std::map<std::string, fusion::FeatureMap> kNoMaps;
  tick.ego_maps = WantsFeatures() ? &features_.at(now.tick).at(tick.ego->id) : &kNoMaps;
  // Ground truth at t in the ego's true frame, around the detector's grid (pipeline/detector).
  sim::EvaluationConfig eval = scenario_.evaluation;
  eval.range = GridTruthRange(detector_.config().grid);
  // Visible means seen by an agent whose message can reach the ego: the channel's range, not the
  // agent selection's comm_range (an RSU beyond comm_range still delivers; what only it saw
  // would otherwise count every fused detection of it as a false positive).
  for (const GroundTruthBox& b : GroundTruth(now, ego, eval, scenario_.channel.range)) {
    tick.truth.push_back({{b.center, b.size, b.yaw},
                          b.visible,
                          sim::ActorClassName(b.cls),
                          b.points_per_agent.at(ego)});
  }
  tick.own_vehicle = OwnVehicle(now, *tick.ego);
  return tick;
}

// Receive: the messages the channel delivers at this noise level with what their senders put in
// them (boxes, sweep, feature maps, each as attacked); the defence's first stage refuses some
// where they enter, before any aligner sees them.
CooperativeRunner::Level CooperativeRunner::Receive(int noise_index, const Tick& tick,
                                                    const LinkGroup& group) {
  const CooperativeFrame& now = history_.Latest();
  const AgentFrame& ego = *tick.ego;
  const double noise = config_.noise_levels[static_cast<std::size_t>(noise_index)];
  sim::ChannelConfig channel_config = scenario_.channel;
  channel_config.sigma_t = noise;
  channel_config.sigma_r = noise;
  const sim::Channel channel(channel_config);
  Level level;
  level.noise_index = noise_index;
  level.noise = noise;
  std::tie(level.pose_noise.sigma_t_m, level.pose_noise.sigma_r_rad) = channel.PoseStdDev();
  level.tick = &tick;
  level.group = &group;
  MessageSizes sizes;
  if (channel.HasLink()) sizes = [&](int sender) { return SizeOf(group, sender); };
  level.messages = pipeline::Receive(history_, ego.id, channel, sizes);
  level.ego_pose = level.messages[0].transmission.noisy_pose;
  if (!WantsMessages()) return level;
  MessageGuard& guard =
      guards_
          .try_emplace({noise, group.name}, config_.defence, channel.MaxDelayFrames(group.max_bits),
                       channel_config.range)
          .first->second;
  for (std::size_t i = 1; i < level.messages.size(); ++i) {
    const Message& m = level.messages[i];
    if (!m.transmission.delivered) continue;
    // The ego's poses of the tick the message says it is from (its stamp), where a delayed
    // message is calibrated and judged, and of the tick its content is really from (sent_at),
    // whose broadcast pose a sender encoding in the ego's frame used; the two differ only for a
    // replayer's lie, which the ego cannot see through.
    const std::int64_t sent_at = now.tick - m.transmission.delay_frames;
    for (const std::int64_t t : {sent_at, now.tick - ClaimedAge(m)}) {
      if (t == now.tick || level.ego_then.count(t) != 0) continue;
      if (const CooperativeFrame* then = history_.At(t)) {
        if (const AgentFrame* e = then->FindAgent(ego.id)) {
          level.ego_then[t] = {channel.Noisy(e->lidar, ego.id, t, true), e->lidar};
        }
      }
    }
    Sender sender;
    sender.message = &m;
    // What the sender put in it when it sent it: a ghost attacker plants its vehicles on the
    // road of that tick, as the ego's sweep of that tick, which the defence judges by, shows it.
    const CooperativeFrame& sent = *history_.At(sent_at);
    const AgentFrame* ego_then = sent.FindAgent(ego.id);
    sender.content = SentContent(m, detections_.at(sent_at).at(m.sender), m.data->cloud,
                                 ego_then ? sent : now, ego_then ? *ego_then : ego, channel);
    const std::string reason =
        config_.defence.enabled() ? guard.Admit(m, sender.content, level.ego_pose, now.tick) : "";
    if (!reason.empty()) {
      level.refused.push_back({m.sender, sender.attacked(), reason});
      continue;
    }
    EncodeMaps(level, &sender);
    level.senders.push_back(std::move(sender));
  }
  return level;
}

// What a sender's messages of the group weigh: its detections of the tick, its sweep, or the
// group's map (with the largest the sender can make, which sets how often it sends).
sim::MessageSize CooperativeRunner::SizeOf(const LinkGroup& group, int sender) const {
  sim::MessageSize size;
  size.max_bits = group.max_bits;
  if (group.kind == MessageKind::kBoxes) {
    size.bits_at = [this, sender, &group](std::int64_t tick) {
      const auto d = detections_.find(tick);
      if (d == detections_.end() || d->second.count(sender) == 0) return group.max_bits;
      return static_cast<double>(kBitsPerBox * d->second.at(sender).size());
    };
  } else if (group.kind == MessageKind::kPoints) {
    size.bits_at = [this, sender, &group](std::int64_t tick) {
      const CooperativeFrame* frame = history_.At(tick);
      const AgentFrame* agent = frame == nullptr ? nullptr : frame->FindAgent(sender);
      if (agent == nullptr) return group.max_bits;
      return static_cast<double>(kBitsPerPoint * agent->cloud.size());
    };
  }
  return size;
}

// The feature maps a sender puts in its message, by method (each encoded as the ego's own map
// of the method was, with the scales or without). With feature_frame "sender" an honest sender's
// maps are the ones it computed at its tick and a corrupted sweep is encoded as sent. With "ego"
// the sender first moves the sweep it sends into the ego's frame of the capture tick as it
// believes it: from its own pose as it sends it and the pose the ego broadcast then. A
// non-finite attacker poisons the maps themselves.
void CooperativeRunner::EncodeMaps(const Level& level, Sender* sender) const {
  if (!WantsFeatures()) return;
  const Message& m = *sender->message;
  const std::int64_t sent_at = history_.Latest().tick - m.transmission.delay_frames;
  const bool ego_frame = config_.feature_frame == FeatureFrame::kEgo;
  DetectorSample sample;
  if (ego_frame) {
    const auto then = level.ego_then.find(sent_at);
    const sim::PlanarPose& ego_pose =
        then != level.ego_then.end() ? then->second.first : level.ego_pose;
    sender->map_from_sender = calib::Between(calib::FromPlanarPose(ego_pose),
                                             calib::FromPlanarPose(m.transmission.noisy_pose));
    // The ego's G: the heights above the ground, as the ego's own sweep.
    sample = EarlyFusionSample(ego_pose, lidar::PointCloud{}, SensorHeight(*level.tick->ego),
                               {{m.transmission.noisy_pose, sender->content.cloud}});
  } else if (sender->content.owned) {
    sample = MakeSample(*sender->content.cloud, SensorHeight(*m.data));
  }
  std::map<std::pair<const Detector*, bool>, fusion::FeatureMap> passes;
  for (const std::string& method : level.group->FeatureMethods()) {
    fusion::FeatureMap& map = sender->maps[method];
    const Detector& d = FeatureDetector(method);
    const bool scales = level.tick->ego_maps->at(method).has_scales();
    if (!ego_frame && !sender->content.owned) {
      map = features_.at(sent_at).at(m.sender).at(method);
    } else if (const auto it = passes.find({&d, scales}); it != passes.end()) {
      map = it->second;
    } else {
      map = passes[{&d, scales}] = fusion::EncodeAgent(d, sample, scales);
    }
    if (fusion::SendsLatent(method)) map = fusion::LatentMessage(d, map);  // what arrives
    if (m.transmission.attack == sim::AttackKind::kNonFinite) map = fusion::WithNonFiniteCells(map);
  }
}

// Calibrate (§3.2): the aligner corrects every sender's pose from the boxes it sent and the
// ego's; the errors before and after are counted for the honest senders. Senders are calibrated
// in groups by the tick they captured their message: a delayed group against the ego's own boxes
// and believed pose of that tick, the result carried to now by the ego's odometry
// (calibrate_at "capture"; "arrival" calibrates everyone against the ego's boxes of now).
void CooperativeRunner::Calibrate(const calib::Aligner& aligner, Level* level) {
  const Tick& tick = *level->tick;
  const std::int64_t now = history_.Latest().tick;
  std::map<std::int64_t, std::vector<std::size_t>> groups;  // capture tick -> senders
  for (std::size_t k = 0; k < level->senders.size(); ++k) {
    const std::int64_t captured = now - ClaimedAge(*level->senders[k].message);
    const bool at_capture = config_.calibrate_at == calib::CalibrateAt::kCapture &&
                            captured != now && level->ego_then.count(captured) != 0;
    groups[at_capture ? captured : now].push_back(k);
  }
  PoseErrors errors;  // of this group's senders: every method of the group reports them
  for (const auto& [captured, members] : groups) {
    const bool then = captured != now;
    const sim::PlanarPose& ego_pose = then ? level->ego_then.at(captured).first : level->ego_pose;
    std::vector<calib::AgentMessage> messages{
        ToCalibMessage(tick.ego->id, ego_pose,
                       then ? detections_.at(captured).at(tick.ego->id) : *tick.ego_boxes)};
    for (const std::size_t k : members) {
      const Sender& s = level->senders[k];
      messages.push_back(
          ToCalibMessage(s.message->sender, s.message->transmission.noisy_pose, s.content.boxes));
    }
    const calib::CalibrationResult result = aligner.Calibrate(messages);
    errors.milliseconds += result.milliseconds;
    ++errors.calls;
    for (const std::size_t k : members) {
      Sender& s = level->senders[k];
      s.calibration = result.Of(s.message->sender);
      s.evidence = {captured, ego_pose, s.calibration};
      if (then) {
        const auto& [believed, truth] = level->ego_then.at(captured);
        s.calibration.corrected = calib::PoseNow(aligner, s.calibration, believed, level->ego_pose,
                                                 truth, tick.ego->lidar);
      }
    }
  }
  for (Sender& s : level->senders) {
    s.placement.reset();                                     // this aligner's Place decides
    if (!s.attacked()) CountPoseErrors(*level, s, &errors);  // calibration quality: honest only
  }
  for (const CellKey& cell : ReceivingCells(aligner.kind(), *level)) {
    tally_.cells[cell].pose_errors.Add(errors);
  }
}

std::vector<CellKey> CooperativeRunner::ReceivingCells(calib::AlignerKind aligner,
                                                       const Level& level) const {
  std::vector<CellKey> cells;
  for (const std::string& method : level.group->methods) {
    if (Receives(method)) cells.push_back({method, aligner, level.noise_index});
  }
  return cells;
}

// Place: the defence's second stage judges each sender at its calibrated pose against the ego's
// free space of the tick it was calibrated at (Sender::evidence), and gives the pose to place it
// with now and the boxes and points it keeps.
void CooperativeRunner::Place(calib::AlignerKind aligner, Level* level) {
  DefenceStats stats;  // of this group's messages: every method of the group reports them
  for (const Level::Refusal& r : level->refused) stats.Count(r.attacked, r.reason);
  for (Sender& s : level->senders) {
    const sim::Transmission& t = s.message->transmission;
    Verdict v;
    if (config_.defence.enabled()) {
      const bool vehicle = s.message->data->kind == sim::AgentKind::kVehicle;
      const Sender::Evidence& e = s.evidence;
      v = Judge(EgoFreeSpace(e.tick), e.ego_pose, t.noisy_pose, e.calibration, vehicle, s.content,
                config_.defence, level->pose_noise);
      // Judged in the frame of its tick, placed in today's: the calibration carried to now, or
      // the received pose where the calibrated one was refuted (placed as aligner "none" places
      // every message: against the ego's believed pose of now, the delay uncorrected).
      v.pose = v.calibration_refuted ? t.noisy_pose : s.calibration.corrected;
      stats.Screened(s.attacked(), v.screening, v.calibration_refuted);
    } else {
      v.pose = s.calibration.corrected;
      v.screening.boxes = s.content.boxes;
      v.screening.cloud = s.content.cloud;
    }
    stats.Count(s.attacked(), v.reason);
    s.placement = std::move(v);
  }
  for (const CellKey& cell : ReceivingCells(aligner, *level)) tally_.cells[cell].defence.Add(stats);
}

const FreeSpaceMap& CooperativeRunner::EgoFreeSpace(std::int64_t tick) {
  if (const auto it = free_spaces_.find(tick); it != free_spaces_.end()) return it->second;
  const CooperativeFrame* frame = history_.At(tick);
  const AgentFrame* ego = frame == nullptr ? nullptr : frame->FindAgent(config_.ego);
  if (ego == nullptr) {
    throw MakeError("cooperative run: the ego's sweep of tick ", tick, " is not in the history");
  }
  const std::optional<Box3d> own = OwnVehicle(*frame, *ego);
  return free_spaces_
      .try_emplace(tick, ego->cloud, SensorHeight(*ego), config_.defence.free_space,
                   own ? &*own : nullptr)
      .first->second;
}

// Fuse with one method over the placed senders, then score.
void CooperativeRunner::Fuse(const MethodInfo& method, calib::AlignerKind aligner,
                             const Level& level) {
  const CellKey cell{method.name, aligner, level.noise_index};
  CellTally& tally = tally_.cells[cell];
  if (!tally.failure.empty()) return;  // failed at an earlier frame
  CellCost& cost = tally.cost;
  const Stopwatch watch;
  std::vector<Detection> boxes;
  try {
    boxes = FuseBoxes(method, aligner, level, &cost);
  } catch (const Error& e) {
    if (!method.fuse) throw;
    // A user's method that fails stops its own cell, not the run: the built-in cells go on.
    tally.failure = e.what();
    std::fprintf(stderr, "codiff: %s; its cell %s/%s @ %g is marked failed, the others go on\n",
                 e.what(), method.name.c_str(), config::NameOf(aligner),
                 tally_.noise_levels[level.noise_index]);
    return;
  }
  cost.milliseconds += watch.Milliseconds();
  ++cost.frames;
  Score(cell, level, boxes);
}

std::vector<Detection> CooperativeRunner::FuseBoxes(const MethodInfo& method,
                                                    calib::AlignerKind aligner, const Level& level,
                                                    CellCost* cost) {
  if (method.fuse) return FuseRegistered(method, aligner, level, cost);
  switch (method.message) {
    case MessageKind::kBoxes:
      return FuseLate(level, method.compensates_motion, cost);
    case MessageKind::kPoints:
      return FuseEarly(level, cost);
    case MessageKind::kFeatures:
      return FuseFeatures(method, aligner, level, cost);
    case MessageKind::kNothing:
      break;
  }
  throw MakeError("cooperative run: '", method.name, "' fuses nothing it receives");
}

std::vector<Detection> CooperativeRunner::FuseLate(const Level& level, bool compensate,
                                                   CellCost* cost) const {
  std::vector<PlacedDetections> placed;
  std::vector<std::vector<Detection>> moved;  // late-mc's boxes, moved to now
  moved.reserve(level.senders.size());
  for (const Sender& s : level.senders) {
    if (!s.placed()) continue;
    const std::vector<Detection>* boxes = &s.placement->screening.boxes;
    if (compensate && ClaimedAge(*s.message) > 0) {
      moved.push_back(Compensated(s));
      boxes = &moved.back();
    }
    placed.push_back({s.placement->pose, boxes});
    CountMessage(*s.message, static_cast<double>(kBitsPerBox * s.placement->screening.boxes.size()),
                 cost);
  }
  return LateFusion(level.ego_pose, *level.tick->ego_boxes, placed, detector_.config().postprocess);
}

// late-mc (and fcooper-mc's box motions): the sender's kept boxes of its capture tick c, moved
// by their velocity between its detections of c - 1 and c (both its own, placed by its odometry:
// its true poses) over the message's age, in the order of the kept boxes. The previous
// message's boxes are the sender's detections as it made them.
std::vector<Detection> CooperativeRunner::Compensated(const Sender& s) const {
  const std::int64_t k = ClaimedAge(*s.message);
  const std::int64_t captured = history_.Latest().tick - k;
  const CooperativeFrame* before = history_.At(captured - 1);
  const AgentFrame* then = before != nullptr ? before->FindAgent(s.message->sender) : nullptr;
  const auto boxes = detections_.find(captured - 1);
  if (then == nullptr || boxes == detections_.end() || boxes->second.count(then->id) == 0) {
    return s.placement->screening.boxes;  // no previous message: nothing to compensate with
  }
  const Eigen::Isometry3d X_now_then =
      s.message->data->lidar.ToIsometry().inverse() * then->lidar.ToIsometry();
  const double step = scenario_.sumo.step;
  return ExtrapolateBoxes(s.placement->screening.boxes, boxes->second.at(then->id), X_now_then,
                          step, static_cast<double>(k) * step);
}

std::int64_t CooperativeRunner::ClaimedAge(const Message& m) const {
  return std::max<std::int64_t>(0, history_.Latest().tick - m.transmission.stamp);
}

int CooperativeRunner::HistoryTicks() const {
  const bool compensates = std::any_of(
      config_.methods.begin(), config_.methods.end(),
      [](const std::string& m) { return FindCooperativeMethod(m)->compensates_motion; });
  const sim::Channel channel(scenario_.channel);
  int oldest = channel.MaxAgeFrames();
  for (const LinkGroup& g : link_groups_) {
    oldest = std::max(oldest, channel.MaxAgeFrames(g.max_bits));
  }
  return oldest + (compensates ? 1 : 0);
}

std::vector<Detection> CooperativeRunner::FuseEarly(const Level& level, CellCost* cost) const {
  std::vector<PlacedCloud> clouds;
  for (const Sender& s : level.senders) {
    if (!s.placed()) continue;
    clouds.push_back({s.placement->pose, s.placement->screening.cloud});
    CountMessage(*s.message,
                 static_cast<double>(kBitsPerPoint * s.placement->screening.cloud->size()), cost);
  }
  const AgentFrame& ego = *level.tick->ego;
  const DetectorSample sample =
      EarlyFusionSample(level.ego_pose, ego.cloud, SensorHeight(ego), clouds);
  std::vector<Detection> boxes =
      early_ != nullptr ? early_->DetectInGroundFrame(sample)
                        : detector_.DetectInGroundFrame(sample, config_.early_max_pillars);
  GroundToLidar(SensorHeight(ego), &boxes);
  return boxes;
}

// Each placed sender's map of `info`'s as the fusion takes it: fcooper-mc's with its moving
// objects moved to now, placed with the pose of the frame it was encoded in.
void CooperativeRunner::PlaceMaps(const MethodInfo& info, calib::AlignerKind aligner,
                                  const Level& level, PlacedMaps* out) const {
  const std::string& method = info.name;
  const AgentFrame& ego = *level.tick->ego;
  out->ego = {&level.tick->ego_maps->at(method), level.ego_pose, 0.0,
              ego.kind == sim::AgentKind::kRsu};
  for (const Sender& s : level.senders) {
    if (!s.placed()) continue;
    const fusion::FeatureMap* map = &s.maps.at(method);
    if (info.compensates_motion && ClaimedAge(*s.message) > 0) {
      const std::vector<fusion::ObjectMotion> motions =
          MotionsInMap(s.placement->screening.boxes, Compensated(s), s.map_from_sender);
      out->moved.push_back(fusion::MoveObjects(*map, motions, FeatureDetector(method).config(),
                                               fusion::FusesScales(method)));
      map = &out->moved.back();
    }
    // The pose of the map's frame M: the sender placed where the ego puts it, and M from there.
    const calib::Pose2d X_w_M =
        calib::Compose(calib::FromPlanarPose(s.placement->pose), calib::Inverse(s.map_from_sender));
    // Confirmed: an aligner calibrated the pose and the defence did not refute the calibration.
    const bool confirmed = calib::Calibrated(*aligners_.at(aligner), s.calibration) &&
                           !s.placement->calibration_refuted;
    out->others.push_back({map, calib::ToPlanarPose(X_w_M, s.placement->pose.position.z()),
                           ClaimedAge(*s.message) * scenario_.sumo.step,
                           s.message->data->kind == sim::AgentKind::kRsu, confirmed});
    out->messages.push_back(s.message);
  }
}

// Counts each fused map's message; a refused one is reported once per agent and reason.
void CooperativeRunner::CountMaps(const std::string& method, const PlacedMaps& placed,
                                  const std::vector<std::string>& refused, CellCost* cost) {
  for (std::size_t i = 0; i < placed.others.size(); ++i) {
    const Message& message = *placed.messages[i];
    if (refused[i].empty()) {
      CountMessage(message, static_cast<double>(fusion::MessageBits(method, *placed.others[i].map)),
                   cost);
    } else if (logged_.insert({message.sender, refused[i]}).second) {
      std::fprintf(stderr, "codiff: agent %d's feature map dropped: %s\n", message.sender,
                   refused[i].c_str());
    }
  }
}

// Warp, fuse, heads (pipeline/fusion/intermediate.h). A feature map cannot be screened box by
// box: it is fused whole or not at all.
std::vector<Detection> CooperativeRunner::FuseFeatures(const MethodInfo& info,
                                                       calib::AlignerKind aligner,
                                                       const Level& level, CellCost* cost) {
  PlacedMaps placed;
  PlaceMaps(info, aligner, level, &placed);
  std::vector<std::string> refused;  // per map, why the fusion dropped it ("" if fused)
  std::vector<Detection> boxes = fusion::IntermediateFusion(FeatureDetector(info.name), info.name,
                                                            placed.ego, placed.others, &refused);
  GroundToLidar(SensorHeight(*level.tick->ego), &boxes);
  CountMaps(info.name, placed, refused, cost);
  return boxes;
}

// A registered feature method's input: the maps warped as FuseFeatures warps them, each fused
// one's message counted as the built-in methods count theirs.
fusion::WarpedMaps CooperativeRunner::WarpForRegistered(const MethodInfo& info,
                                                        calib::AlignerKind aligner,
                                                        const Level& level, CellCost* cost) {
  PlacedMaps placed;
  PlaceMaps(info, aligner, level, &placed);
  std::vector<std::string> refused;
  fusion::WarpedMaps maps =
      fusion::WarpMaps(FeatureDetector(info.name), placed.ego, placed.others, &refused);
  CountMaps(info.name, placed, refused, cost);
  return maps;
}

FusionInput::Sender CooperativeRunner::InputOf(const Sender& s, calib::AlignerKind aligner) const {
  FusionInput::Sender in;
  in.id = s.message->sender;
  in.infrastructure = s.message->data->kind == sim::AgentKind::kRsu;
  in.pose = s.placement->pose;
  in.pose_confirmed =
      calib::Calibrated(*aligners_.at(aligner), s.calibration) && !s.placement->calibration_refuted;
  in.age_s = static_cast<double>(ClaimedAge(*s.message)) * scenario_.sumo.step;
  in.boxes = &s.placement->screening.boxes;
  in.cloud = s.placement->screening.cloud;
  return in;
}

// A method registered at run time: what the ego has of each placed sender, in FusionInput's
// terms (a feature method's maps warped into the ego's grid); its boxes must be finite.
std::vector<Detection> CooperativeRunner::FuseRegistered(const MethodInfo& method,
                                                         calib::AlignerKind aligner,
                                                         const Level& level, CellCost* cost) {
  const AgentFrame& ego = *level.tick->ego;
  FusionInput input;
  input.frame = FrameId();
  input.ego_pose = level.ego_pose;
  input.ego_cloud = &ego.cloud;
  input.ego_sensor_height = SensorHeight(ego);
  input.ego_boxes = level.tick->ego_boxes;
  input.postprocess = &detector_.config().postprocess;
  for (const Sender& s : level.senders) {
    if (!s.placed()) continue;
    const FusionInput::Sender in = InputOf(s, aligner);
    input.senders.push_back(in);
    if (method.message == MessageKind::kFeatures) continue;  // counted as its maps are fused
    const double bits =
        method.message == MessageKind::kBoxes
            ? static_cast<double>(kBitsPerBox * in.boxes->size())
            : static_cast<double>(kBitsPerPoint * (in.cloud ? in.cloud->size() : 0));
    CountMessage(*s.message, bits, cost);
  }
  fusion::WarpedMaps maps;
  if (method.message == MessageKind::kFeatures) {
    maps = WarpForRegistered(method, aligner, level, cost);
    if (maps.empty()) return {};  // the ego's sweep filled no pillar: as the built-in methods
    input.maps = &maps;
    input.detector = &FeatureDetector(method.name);
  }
  std::vector<Detection> boxes = method.fuse(input);
  for (const Detection& d : boxes) {
    const bool finite = d.box.center.allFinite() && d.box.size.allFinite() &&
                        std::isfinite(d.box.yaw) && std::isfinite(d.score);
    if (!finite) {
      throw MakeError("method '", method.name, "' at frame ", input.frame, ": a non-finite box");
    }
  }
  return boxes;
}

// A fused message's size and its age on arrival (delay and time on the link, in whole frames).
void CooperativeRunner::CountMessage(const Message& m, double bits, CellCost* cost) const {
  cost->bits += bits;
  cost->age_ms += m.transmission.delay_frames * scenario_.sumo.step * 1000.0;
  ++cost->messages;
}

std::string CooperativeRunner::FrameId() const {
  const std::string at = std::to_string(history_.Latest().tick);
  return episode_.empty() ? at : episode_ + ":" + at;
}

// Score: the boxes, less the ego's own body, against the ground truth of tick t.
void CooperativeRunner::Score(const CellKey& cell, const Level& level,
                              const std::vector<Detection>& boxes) {
  const Tick& tick = *level.tick;
  EvalFrame f;
  f.id = FrameId();
  const std::vector<Detection> kept =
      tick.own_vehicle ? DropOwnVehicle(boxes, *tick.own_vehicle) : boxes;
  for (const Detection& d : kept) f.detections.push_back({d.box, d.score});
  f.ground_truth = tick.truth;
  tally_.cells[cell].frames.push_back(std::move(f));
}

const Detector& CooperativeRunner::FeatureDetector(const std::string& method) const {
  const auto it = feature_.find(method);
  return it == feature_.end() ? detector_ : *it->second;
}

bool CooperativeRunner::Receives(const std::string& method) {
  return FindCooperativeMethod(method)->message != MessageKind::kNothing;
}

bool CooperativeRunner::WantsMessages() const {
  return std::any_of(config_.methods.begin(), config_.methods.end(), Receives);
}

void CooperativeRunner::CountPoseErrors(const Level& level, const Sender& sender,
                                        PoseErrors* errors) {
  const sim::Transmission& t = sender.message->transmission;
  const calib::AgentCalibration& c = sender.calibration;
  const sim::PlanarPose& truth = level.tick->ego->lidar;
  const auto [before_m, before_deg] =
      RelativePoseError(level.ego_pose, t.noisy_pose, truth, t.true_pose);
  const auto [after_m, after_deg] =
      RelativePoseError(level.ego_pose, c.corrected, truth, t.true_pose);
  errors->before_m.push_back(before_m), errors->before_deg.push_back(before_deg);
  errors->after_m.push_back(after_m), errors->after_deg.push_back(after_deg);
  ++errors->senders;
  if (c.fallback == calib::Fallback::kNone) return;
  ++errors->fallbacks;
  ++errors->reasons[calib::FallbackName(c.fallback)];
  // A sender rejected for what it sent (not for a scene that was hard to match) is reported
  // once per agent and reason; the ego goes on with the others.
  const bool suspicious = c.fallback == calib::Fallback::kInvalidMessage ||
                          c.fallback == calib::Fallback::kImplausibleCorrection;
  if (suspicious && logged_.insert({c.agent_id, calib::FallbackName(c.fallback)}).second) {
    std::fprintf(stderr, "codiff: agent %d kept at its received pose (%s): %s\n", c.agent_id,
                 calib::FallbackName(c.fallback), c.reason.c_str());
  }
}

}  // namespace codiff::pipeline
