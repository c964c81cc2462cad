#include "pipeline/cooperative/runner.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>

#include "pipeline/cooperative/attacks.h"
#include "pipeline/cooperative/fusion.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/ground_truth.h"
#include "sim/error.h"
#include "sim/stopwatch.h"

namespace codiff::pipeline {

namespace {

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

// The agent's own vehicle in its LiDAR frame, grown by 0.2 m a side (none for an RSU).
std::optional<Box3d> OwnVehicle(const CooperativeFrame& frame, const AgentFrame& agent) {
  for (const sim::Actor& a : frame.actors) {
    if (a.uid != agent.actor_uid || agent.actor_uid < 0) continue;
    Box3d box;
    box.center = agent.lidar.ToIsometry().inverse() * a.center;
    box.size = a.size + Eigen::Vector3d(0.4, 0.4, 0.0);
    box.yaw = a.yaw - agent.lidar.yaw;
    return box;
  }
  return std::nullopt;
}

}  // namespace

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
  require(!aligners.empty(), "aligners", "at least one of none, pcm, coalign, roco");
  require(!noise_levels.empty(), "noise", "at least one level");
  for (const double n : noise_levels) require(n >= 0 && n <= 10, "noise", "levels in [0, 10]");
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
      config_(config),
      history_capacity_(static_cast<std::size_t>(sim::Channel(scenario.channel).MaxAgeFrames()) +
                        1),
      history_(history_capacity_) {
  config.Validate("cooperative config");
  for (const std::string& name : config.aligners) {
    aligners_[name] = calib::MakeAligner(name, config.calibration);  // throws on unknown names
  }
  for (const auto& [method, weights] : feature_) {
    const MethodInfo* info = FindCooperativeMethod(method);
    if (info == nullptr || info->message != MessageKind::kFeatures || weights == nullptr) {
      throw MakeError("cooperative run: feature weights for '", method,
                      "', which is not a feature-fusion method");
    }
    const std::string& trained_for = weights->config().trained_for;
    if (trained_for != "single" && trained_for != method) {
      throw MakeError("cooperative run: weights trained for '", trained_for, "' given for '",
                      method, "'");
    }
  }
}

const Detector& CooperativeRunner::FeatureDetector(const std::string& method) const {
  const auto it = feature_.find(method);
  return it == feature_.end() ? detector_ : *it->second;
}

std::vector<std::string> CooperativeRunner::FeatureMethods() const {
  std::vector<std::string> methods;
  for (const std::string& m : config_.methods) {
    const MethodInfo* info = FindCooperativeMethod(m);
    if (info != nullptr && info->message == MessageKind::kFeatures) methods.push_back(m);
  }
  return methods;
}

void CooperativeRunner::BeginEpisode(const std::string& episode) {
  if (!episodes_.insert(episode).second) {
    throw MakeError("cooperative run: episode '", episode, "' began twice");
  }
  episode_ = episode;
  history_ = FrameHistory(history_capacity_);
  detections_.clear();
  guards_.clear();  // replay and staleness checks are per episode: ticks restart
}

void CooperativeRunner::Process(CooperativeFrame frame) {
  // Every agent runs its detector once on its own sweep: its boxes and, for the feature methods,
  // the BEV map it sends (both reused by delayed messages of later ticks).
  // A method with weights of its own encodes with them; the others share the detector's pass.
  auto& detected = detections_[frame.tick];
  const std::vector<std::string> feature_methods = FeatureMethods();
  for (const AgentFrame& agent : frame.agents) {
    const double height = SensorHeight(agent);
    if (feature_methods.empty()) {
      detected[agent.id] = detector_.Detect(agent.cloud, height);
      continue;
    }
    const DetectorSample sample = MakeSample(agent.cloud, height);
    fusion::EncodedAgent encoded = fusion::EncodeAndDetect(detector_, sample);
    for (Detection& d : encoded.boxes) d.box.center.z() -= height;  // G -> L
    detected[agent.id] = std::move(encoded.boxes);
    auto& maps = features_[frame.tick][agent.id];
    for (const std::string& m : feature_methods) {
      const Detector& d = FeatureDetector(m);
      maps[m] = &d == &detector_ ? encoded.map : fusion::EncodeAgent(d, sample);
    }
  }
  history_.Push(std::move(frame));
  const CooperativeFrame& now = history_.Latest();
  while (!detections_.empty() && history_.At(detections_.begin()->first) == nullptr) {
    detections_.erase(detections_.begin());
  }
  while (!features_.empty() && history_.At(features_.begin()->first) == nullptr) {
    features_.erase(features_.begin());
  }
  const std::size_t ego = now.IndexOfAgent(config_.ego, "cooperative run ego");

  // Ground truth at t in the ego's true frame, around the detector's grid (pipeline/detector).
  sim::EvaluationConfig eval = scenario_.evaluation;
  eval.range = GridTruthRange(detector_.config().grid);
  // Visible means seen by an agent whose message can reach the ego: the channel's range, not the
  // agent selection's comm_range (an RSU beyond comm_range still delivers; what only it saw
  // would otherwise count every fused detection of it as a false positive).
  std::vector<GtBox> truth;
  for (const GroundTruthBox& b : GroundTruth(now, ego, eval, scenario_.channel.range)) {
    truth.push_back({{b.center, b.size, b.yaw}, b.visible, sim::ActorClassName(b.cls)});
  }
  // What the ego's own sweep proves free, for checking every sender
  // (pipeline/cooperative/defence.h).
  const std::optional<Box3d> self = OwnVehicle(now, now.agents[ego]);
  std::optional<FreeSpaceMap> free_space;
  if (config_.defence.enabled() && WantsMessages()) {
    free_space.emplace(now.agents[ego].cloud, SensorHeight(now.agents[ego]),
                       config_.defence.free_space, self ? &*self : nullptr);
  }
  for (const double noise : config_.noise_levels) {
    EvaluateLevel(noise, ego, truth, self ? &*self : nullptr, free_space ? &*free_space : nullptr);
  }
  ++frames_;
}

void CooperativeRunner::EvaluateLevel(double noise, std::size_t ego_index,
                                      const std::vector<GtBox>& truth, const Box3d* own_vehicle,
                                      const FreeSpaceMap* free_space) {
  const CooperativeFrame& now = history_.Latest();
  const AgentFrame& ego = now.agents[ego_index];
  sim::ChannelConfig channel_config = scenario_.channel;
  channel_config.sigma_t = noise;
  channel_config.sigma_r = noise;
  const sim::Channel channel(channel_config);
  const std::vector<Message> messages = Receive(history_, ego.id, channel);
  const sim::PlanarPose& ego_pose = messages[0].transmission.noisy_pose;
  const std::vector<Detection>& ego_boxes = detections_.at(now.tick).at(ego.id);
  static const std::map<std::string, fusion::FeatureMap> kNoMaps;
  const auto& ego_maps = WantsFeatures() ? features_.at(now.tick).at(ego.id) : kNoMaps;
  Level level{noise,  &ego,        ego_pose,   &ego_boxes, &ego_maps,
              &truth, own_vehicle, free_space, {},         {}};
  if (Wants("none")) cells_[{"none", "-", noise}].push_back(FrameOf(level, ego_boxes));
  if (!WantsMessages()) return;

  // The delivered messages with what their senders put in them; the defence's first stage
  // refuses some where they enter, before any aligner sees them.
  MessageGuard& guard =
      guards_.try_emplace(noise, config_.defence, channel.MaxDelayFrames(), channel_config.range)
          .first->second;
  for (std::size_t i = 1; i < messages.size(); ++i) {
    const Message& m = messages[i];
    if (!m.transmission.delivered) continue;
    const std::int64_t tick = now.tick - m.transmission.delay_frames;
    MessageContent content =
        SentContent(m, detections_.at(tick).at(m.sender), m.data->cloud, now, ego, channel);
    const bool attacked = !m.transmission.attack.empty();
    const std::string reason =
        config_.defence.enabled() ? guard.Admit(m, content, ego_pose, now.tick) : "";
    if (!reason.empty()) {
      level.refused.emplace_back(attacked, reason);
      continue;
    }
    // An honest sender's maps are the ones it computed at its tick; a corrupted sweep is encoded
    // as sent, and a non-finite attacker poisons the maps themselves.
    std::map<std::string, fusion::FeatureMap> maps;
    for (const std::string& method : FeatureMethods()) {
      fusion::FeatureMap& map = maps[method];
      map = content.owned ? fusion::EncodeAgent(FeatureDetector(method),
                                                MakeSample(*content.cloud, SensorHeight(*m.data)))
                          : features_.at(tick).at(m.sender).at(method);
      if (m.transmission.attack == "nonfinite") map = fusion::WithNonFiniteCells(map);
    }
    level.incoming.push_back({&m, std::move(content), std::move(maps)});
  }
  std::vector<calib::AgentMessage> calib_messages{ToCalibMessage(ego.id, ego_pose, ego_boxes)};
  for (const Incoming& in : level.incoming) {
    calib_messages.push_back(
        ToCalibMessage(in.message->sender, in.message->transmission.noisy_pose, in.content.boxes));
  }
  for (const auto& [name, aligner] : aligners_) {
    FuseWith(name, aligner->Calibrate(calib_messages), level);
  }
}

EvalFrame CooperativeRunner::FrameOf(const Level& level,
                                     const std::vector<Detection>& boxes) const {
  EvalFrame f;
  const std::string tick = std::to_string(history_.Latest().tick);
  f.id = episode_.empty() ? tick : episode_ + ":" + tick;
  const std::vector<Detection> kept =
      level.own_vehicle ? DropOwnVehicle(boxes, *level.own_vehicle) : boxes;
  for (const Detection& d : kept) f.detections.push_back({d.box, d.score});
  f.ground_truth = *level.truth;
  return f;
}

bool CooperativeRunner::Wants(const char* method) const {
  return std::find(config_.methods.begin(), config_.methods.end(), method) != config_.methods.end();
}

bool CooperativeRunner::WantsMessages() const {
  return std::any_of(config_.methods.begin(), config_.methods.end(),
                     [](const std::string& m) { return m != "none"; });
}

void CooperativeRunner::CountPoseErrors(const Level& level, const sim::Transmission& t,
                                        const calib::AgentCalibration& c, PoseErrors* errors) {
  const auto [before_m, before_deg] =
      RelativePoseError(level.ego_pose, t.noisy_pose, level.ego->lidar, t.true_pose);
  const auto [after_m, after_deg] =
      RelativePoseError(level.ego_pose, c.corrected, level.ego->lidar, t.true_pose);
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

void CooperativeRunner::FuseWith(const std::string& name, const calib::CalibrationResult& result,
                                 const Level& level) {
  PoseErrors& errors = pose_errors_[{name, level.noise}];
  errors.milliseconds += result.milliseconds;
  ++errors.calls;
  DefenceStats& stats = defence_[{name, level.noise}];
  for (const auto& [attacked, reason] : level.refused) stats.Count(attacked, reason);
  const bool defend = config_.defence.enabled() && level.free_space != nullptr;
  std::vector<Screening> screened;
  screened.reserve(level.incoming.size());
  std::vector<PlacedDetections> placed;
  std::vector<PlacedCloud> clouds;
  std::vector<std::size_t> kept;       // incoming messages fused
  std::vector<sim::PlanarPose> poses;  // of `kept`
  for (std::size_t k = 0; k < level.incoming.size(); ++k) {
    const sim::Transmission& t = level.incoming[k].message->transmission;
    const MessageContent& content = level.incoming[k].content;
    const calib::AgentCalibration& c = result.agents[k + 1];
    const bool attacked = !t.attack.empty();
    if (!attacked) CountPoseErrors(level, t, c, &errors);  // calibration quality: honest only
    Verdict v;
    if (defend) {
      const bool vehicle = level.incoming[k].message->data->kind == sim::AgentKind::kVehicle;
      v = Judge(*level.free_space, level.ego_pose, t.noisy_pose, c, vehicle, content,
                config_.defence);
      stats.Screened(attacked, v.screening, v.calibration_refuted);
    } else {
      v.pose = c.corrected;
      v.screening.boxes = content.boxes;
      v.screening.cloud = content.cloud;
    }
    const std::string reason = v.reason;
    screened.push_back(std::move(v.screening));
    stats.Count(attacked, reason);
    if (!reason.empty()) continue;
    placed.push_back({v.pose, &screened.back().boxes});
    clouds.push_back({v.pose, screened.back().cloud});
    // A feature map cannot be screened box by box: it is fused whole or not at all.
    kept.push_back(k);
    poses.push_back(v.pose);
  }
  const AgentFrame& ego = *level.ego;
  if (Wants("late")) {
    const Stopwatch watch;
    std::vector<Detection> boxes =
        LateFusion(level.ego_pose, *level.ego_boxes, placed, detector_.config().postprocess);
    CellCost& cost = costs_[{"late", name, level.noise}];
    cost.milliseconds += watch.Milliseconds();
    for (const PlacedDetections& p : placed) cost.bits += kBitsPerBox * p.boxes->size();
    cost.messages += placed.size(), ++cost.frames;
    cells_[{"late", name, level.noise}].push_back(FrameOf(level, boxes));
  }
  if (Wants("early")) {
    const Stopwatch watch;
    const DetectorSample sample =
        EarlyFusionSample(level.ego_pose, ego.cloud, SensorHeight(ego), clouds);
    std::vector<Detection> boxes = early_ != nullptr
                                       ? early_->Detect(sample)
                                       : detector_.Detect(sample, config_.early_max_pillars);
    for (Detection& d : boxes) d.box.center.z() -= SensorHeight(ego);
    CellCost& cost = costs_[{"early", name, level.noise}];
    cost.milliseconds += watch.Milliseconds();
    for (const PlacedCloud& c : clouds) cost.bits += kBitsPerPoint * c.cloud->size();
    cost.messages += clouds.size(), ++cost.frames;
    cells_[{"early", name, level.noise}].push_back(FrameOf(level, boxes));
  }
  if (WantsFeatures()) FuseFeatures(name, level, kept, poses);
}

void CooperativeRunner::FuseFeatures(const std::string& aligner, const Level& level,
                                     const std::vector<std::size_t>& kept,
                                     const std::vector<sim::PlanarPose>& poses) {
  for (const std::string& method : FeatureMethods()) {
    std::vector<fusion::PlacedMap> maps;
    for (std::size_t i = 0; i < kept.size(); ++i) {
      maps.push_back({&level.incoming[kept[i]].maps.at(method), poses[i]});
    }
    const Stopwatch watch;
    std::vector<std::string> refused;
    std::vector<Detection> boxes =
        fusion::IntermediateFusion(FeatureDetector(method), method, level.ego_pose,
                                   level.ego_maps->at(method), maps, &refused);
    for (Detection& d : boxes) d.box.center.z() -= SensorHeight(*level.ego);  // G -> L
    CellCost& cost = costs_[{method, aligner, level.noise}];
    cost.milliseconds += watch.Milliseconds();
    ++cost.frames;
    for (std::size_t i = 0; i < maps.size(); ++i) {
      const int sender = level.incoming[kept[i]].message->sender;
      if (refused[i].empty()) {
        cost.bits += static_cast<double>(maps[i].map->bits()), ++cost.messages;
      } else if (logged_.insert({sender, refused[i]}).second) {
        std::fprintf(stderr, "codiff: agent %d's feature map dropped: %s\n", sender,
                     refused[i].c_str());
      }
    }
    cells_[{method, aligner, level.noise}].push_back(FrameOf(level, boxes));
  }
}

}  // namespace codiff::pipeline
