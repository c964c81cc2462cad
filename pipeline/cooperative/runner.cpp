#include "pipeline/cooperative/runner.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

#include "pipeline/cooperative/fusion.h"
#include "pipeline/ground_truth.h"
#include "pipeline/statistics.h"
#include "sim/error.h"
#include "sim/sumo_convert.h"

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

}  // namespace

void CooperativeConfig::Validate(const std::string& source) const {
  auto require = [&](bool ok, const char* field, const std::string& expectation) {
    if (!ok) throw MakeError(source, ": '", field, "': expected ", expectation);
  };
  require(!methods.empty(), "methods", "at least one of none, late, early");
  for (const std::string& m : methods) {
    require(m == "none" || m == "late" || m == "early", "methods",
            "none | late | early, got '" + m + "'");
  }
  require(!aligners.empty(), "aligners", "at least one of none, pcm, coalign, roco");
  require(!noise_levels.empty(), "noise", "at least one level");
  for (const double n : noise_levels) require(n >= 0 && n <= 10, "noise", "levels in [0, 10]");
  require(early_max_pillars >= 1, "early_max_pillars", ">= 1");
  calibration.Validate(source);
}

CooperativeRunner::CooperativeRunner(const Detector& detector, const sim::Scenario& scenario,
                                     const CooperativeConfig& config)
    : detector_(detector),
      scenario_(scenario),
      config_(config),
      history_(static_cast<std::size_t>(sim::Channel(scenario.channel).MaxDelayFrames()) + 1) {
  config.Validate("cooperative config");
  for (const std::string& name : config.aligners) {
    aligners_[name] = calib::MakeAligner(name, config.calibration);  // throws on unknown names
  }
}

void CooperativeRunner::Process(CooperativeFrame frame) {
  // Every agent detects once on its own sweep (reused by delayed messages of later ticks).
  auto& detected = detections_[frame.tick];
  for (const AgentFrame& agent : frame.agents) {
    detected[agent.id] = detector_.Detect(agent.cloud, SensorHeight(agent));
  }
  history_.Push(std::move(frame));
  const CooperativeFrame& now = history_.Latest();
  while (!detections_.empty() && history_.At(detections_.begin()->first) == nullptr) {
    detections_.erase(detections_.begin());
  }
  const std::size_t ego = now.IndexOfAgent(config_.ego, "cooperative run ego");

  // Ground truth at t in the ego's true frame, around the detector's grid (pipeline/detector).
  sim::EvaluationConfig eval = scenario_.evaluation;
  eval.range = GridTruthRange(detector_.config().grid);
  std::vector<GtBox> truth;
  for (const GroundTruthBox& b : GroundTruth(now, ego, eval, scenario_.agents.comm_range)) {
    truth.push_back({{b.center, b.size, b.yaw}, b.visible});
  }
  for (const double noise : config_.noise_levels) EvaluateLevel(noise, ego, truth);
  ++frames_;
}

void CooperativeRunner::EvaluateLevel(double noise, std::size_t ego_index,
                                      const std::vector<GtBox>& truth) {
  const CooperativeFrame& now = history_.Latest();
  const AgentFrame& ego = now.agents[ego_index];
  sim::ChannelConfig channel_config = scenario_.channel;
  channel_config.sigma_t = noise;
  channel_config.sigma_r = noise;
  const sim::Channel channel(channel_config);
  const std::vector<Message> messages = Receive(history_, ego.id, channel);
  const sim::PlanarPose& ego_pose = messages[0].transmission.noisy_pose;
  const std::vector<Detection>& ego_boxes = detections_.at(now.tick).at(ego.id);
  auto frame_of = [&](std::vector<Detection> boxes) {
    EvalFrame f;
    f.id = std::to_string(now.tick);
    for (const Detection& d : boxes) f.detections.push_back({d.box, d.score});
    f.ground_truth = truth;
    return f;
  };
  const auto wants = [&](const char* m) {
    return std::find(config_.methods.begin(), config_.methods.end(), m) != config_.methods.end();
  };
  if (wants("none")) cells_[{"none", "-", noise}].push_back(frame_of(ego_boxes));
  if (!wants("late") && !wants("early")) return;

  // The delivered messages, as the aligners see them: ego first.
  std::vector<const Message*> delivered;
  std::vector<calib::AgentMessage> calib_messages{ToCalibMessage(ego.id, ego_pose, ego_boxes)};
  for (std::size_t i = 1; i < messages.size(); ++i) {
    if (!messages[i].transmission.delivered) continue;
    const std::int64_t tick = now.tick - messages[i].transmission.delay_frames;
    delivered.push_back(&messages[i]);
    calib_messages.push_back(ToCalibMessage(messages[i].sender, messages[i].transmission.noisy_pose,
                                            detections_.at(tick).at(messages[i].sender)));
  }
  for (const auto& [name, aligner] : aligners_) {
    const calib::CalibrationResult result = aligner->Calibrate(calib_messages);
    PoseErrors& errors = pose_errors_[{name, noise}];
    errors.milliseconds += result.milliseconds;
    ++errors.calls;
    std::vector<PlacedDetections> placed;
    std::vector<PlacedCloud> clouds;
    for (std::size_t k = 0; k < delivered.size(); ++k) {
      const sim::Transmission& t = delivered[k]->transmission;
      const calib::AgentCalibration& c = result.agents[k + 1];
      const auto [before_m, before_deg] =
          RelativePoseError(ego_pose, t.noisy_pose, ego.lidar, t.true_pose);
      const auto [after_m, after_deg] =
          RelativePoseError(ego_pose, c.corrected, ego.lidar, t.true_pose);
      errors.before_m.push_back(before_m), errors.before_deg.push_back(before_deg);
      errors.after_m.push_back(after_m), errors.after_deg.push_back(after_deg);
      ++errors.senders;
      if (c.fallback != calib::Fallback::kNone) {
        ++errors.fallbacks;
        ++errors.reasons[calib::FallbackName(c.fallback)];
        // A sender rejected for what it sent (not for a scene that was hard to match) is
        // reported once per agent and reason; the ego goes on with the others.
        const bool suspicious = c.fallback == calib::Fallback::kInvalidMessage ||
                                c.fallback == calib::Fallback::kImplausibleCorrection;
        if (suspicious && logged_.insert({c.agent_id, calib::FallbackName(c.fallback)}).second) {
          std::fprintf(stderr, "codiff: agent %d kept at its received pose (%s): %s\n", c.agent_id,
                       calib::FallbackName(c.fallback), c.reason.c_str());
        }
      }
      placed.push_back(
          {c.corrected, &detections_.at(now.tick - t.delay_frames).at(delivered[k]->sender)});
      clouds.push_back({c.corrected, &delivered[k]->data->cloud});
    }
    if (wants("late")) {
      cells_[{"late", name, noise}].push_back(
          frame_of(LateFusion(ego_pose, ego_boxes, placed, detector_.config().postprocess)));
    }
    if (wants("early")) {
      const DetectorSample sample =
          EarlyFusionSample(ego_pose, ego.cloud, SensorHeight(ego), clouds);
      std::vector<Detection> boxes = detector_.Detect(sample, config_.early_max_pillars);
      for (Detection& d : boxes) d.box.center.z() -= SensorHeight(ego);
      cells_[{"early", name, noise}].push_back(frame_of(std::move(boxes)));
    }
  }
}

CooperativeReport CooperativeRunner::Report(const std::string& source) const {
  CooperativeReport report;
  report.source = source;
  report.frames = frames_;
  for (const auto& [key, frames] : cells_) {
    const auto& [method, aligner, noise] = key;
    EvalOptions options;
    options.range = GridEvalRange(detector_.config().grid);
    const EvalResult r = Evaluate(frames, options);
    CooperativeRow row;
    row.method = method, row.aligner = aligner, row.noise = noise;
    row.ap30 = r.Ap(0.3), row.ap50 = r.Ap(0.5), row.ap70 = r.Ap(0.7);
    row.ground_truth = r.rows.empty() ? 0 : r.rows[0].ground_truth;
    const auto it = pose_errors_.find({aligner, noise});
    if (it != pose_errors_.end()) {
      const PoseErrors& e = it->second;
      row.median_before_m = Percentile(e.before_m, 0.5);
      row.median_after_m = Percentile(e.after_m, 0.5);
      row.median_before_deg = Percentile(e.before_deg, 0.5);
      row.median_after_deg = Percentile(e.after_deg, 0.5);
      row.fallback_rate = e.senders ? static_cast<double>(e.fallbacks) / e.senders : 0.0;
      row.calibrate_ms = e.calls ? e.milliseconds / e.calls : 0.0;
      row.fallback_reasons = e.reasons;
    }
    report.rows.push_back(row);
  }
  // Methods in the order none, late, early; then aligner; then noise.
  const auto rank = [](const std::string& m) { return m == "none" ? 0 : m == "late" ? 1 : 2; };
  std::stable_sort(report.rows.begin(), report.rows.end(),
                   [&](const CooperativeRow& a, const CooperativeRow& b) {
                     return std::make_tuple(rank(a.method), a.aligner, a.noise) <
                            std::make_tuple(rank(b.method), b.aligner, b.noise);
                   });
  return report;
}

std::string CooperativeReport::Table() const {
  std::ostringstream out;
  out << source << ", " << frames << " frames\n";
  char line[200];
  std::snprintf(line, sizeof(line), "%-7s %-8s %6s %7s %7s %7s %6s  %-17s %-17s %6s %7s\n",
                "method", "aligner", "noise", "AP@0.3", "AP@0.5", "AP@0.7", "GT", "pose err m b->a",
                "pose err deg b->a", "fallbk", "ms");
  out << line;
  for (const CooperativeRow& r : rows) {
    char pose_m[32] = "-", pose_deg[32] = "-", fall[16] = "-", ms[16] = "-";
    if (r.method != "none") {
      std::snprintf(pose_m, sizeof(pose_m), "%.3f -> %.3f", r.median_before_m, r.median_after_m);
      std::snprintf(pose_deg, sizeof(pose_deg), "%.3f -> %.3f", r.median_before_deg,
                    r.median_after_deg);
      std::snprintf(fall, sizeof(fall), "%.2f", r.fallback_rate);
      std::snprintf(ms, sizeof(ms), "%.2f", r.calibrate_ms);
    }
    std::snprintf(line, sizeof(line),
                  "%-7s %-8s %6.2f %7.4f %7.4f %7.4f %6lld  %-17s %-17s %6s %7s\n",
                  r.method.c_str(), r.aligner.c_str(), r.noise, r.ap30, r.ap50, r.ap70,
                  static_cast<long long>(r.ground_truth), pose_m, pose_deg, fall, ms);
    out << line;
  }
  for (const CooperativeRow& r : rows) {
    if (r.method != "late" || r.fallback_reasons.empty()) continue;  // same for every method
    out << "  fallbacks " << r.aligner << " @ " << r.noise << ":";
    for (const auto& [reason, count] : r.fallback_reasons) out << " " << reason << " " << count;
    out << "\n";
  }
  out << "(noise: sigma_t m = sigma_r deg; pose errors: median relative-pose error of delivered "
         "senders before -> after the aligner; AP: BEV IoU, VOC all-point, global sorting)\n";
  return out.str();
}

std::string CooperativeReport::Json() const {
  nlohmann::ordered_json rows_json = nlohmann::ordered_json::array();
  for (const CooperativeRow& r : rows) {
    rows_json.push_back({{"method", r.method},
                         {"aligner", r.aligner},
                         {"noise", r.noise},
                         {"ap30", r.ap30},
                         {"ap50", r.ap50},
                         {"ap70", r.ap70},
                         {"ground_truth", r.ground_truth},
                         {"pose_error_before_m", r.median_before_m},
                         {"pose_error_after_m", r.median_after_m},
                         {"pose_error_before_deg", r.median_before_deg},
                         {"pose_error_after_deg", r.median_after_deg},
                         {"fallback_rate", r.fallback_rate},
                         {"calibrate_ms", r.calibrate_ms},
                         {"fallback_reasons", r.fallback_reasons}});
  }
  return nlohmann::ordered_json{{"source", source}, {"frames", frames}, {"rows", rows_json}}.dump(
             1) +
         "\n";
}

}  // namespace codiff::pipeline
