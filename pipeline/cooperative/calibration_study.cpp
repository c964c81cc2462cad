#include "pipeline/cooperative/calibration_study.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "pipeline/cooperative/fusion.h"
#include "pipeline/ground_truth.h"
#include "pipeline/statistics.h"
#include "sim/base/random.h"
#include "sim/channel.h"
#include "sim/sumo_convert.h"

namespace codiff::pipeline {

namespace {

constexpr double kDeg = 180.0 / M_PI;

// The channel that gives every agent's believed pose Gaussian noise of `sigma` (m and degrees).
sim::Channel NoisyChannel(double sigma, std::int64_t seed) {
  sim::ChannelConfig channel_config;
  channel_config.sigma_t = sigma;
  channel_config.sigma_r = sigma;
  channel_config.seed = seed;
  return sim::Channel(channel_config);
}

// The actors the boxes are of, where they are of one.
std::set<int> TruthIds(const std::vector<calib::BoxMeasurement>& boxes) {
  std::set<int> ids;
  for (const calib::BoxMeasurement& b : boxes) {
    if (b.truth_uid >= 0) ids.insert(b.truth_uid);
  }
  return ids;
}

// How many of the matches pair the ego's box and the sender's of the same actor.
std::int64_t CorrectMatches(const calib::AgentCalibration& c,
                            const std::vector<calib::BoxMeasurement>& ego_boxes,
                            const std::vector<calib::BoxMeasurement>& boxes) {
  std::int64_t correct = 0;
  for (const auto& [p, q] : c.matches) {
    const int uid = ego_boxes[p].truth_uid;
    correct += uid >= 0 && uid == boxes[q].truth_uid;
  }
  return correct;
}

// How many actors the sender's boxes and the ego's (`ego_ids`) both hold.
std::size_t SharedActors(const std::vector<calib::BoxMeasurement>& boxes,
                         const std::set<int>& ego_ids) {
  std::set<int> shared;
  for (const calib::BoxMeasurement& b : boxes) {
    if (b.truth_uid >= 0 && ego_ids.count(b.truth_uid)) shared.insert(b.truth_uid);
  }
  return shared.size();
}

}  // namespace

CalibrationStudy::CalibrationStudy(const CalibrationStudyConfig& config, const Detector* detector)
    : config_(config), detector_(detector) {
  for (const calib::AlignerKind kind : config.aligners) {
    aligners_[config::NameOf(kind)] = calib::MakeAligner(kind, config.calibration);
  }
}

std::vector<CalibrationStudy::Sent> CalibrationStudy::SentAt(const CooperativeFrame& frame) const {
  sim::EvaluationConfig everywhere;
  everywhere.range = {-1e4, -1e4, -1e9, 1e4, 1e4, 1e9};
  std::vector<Sent> sent(frame.agents.size());
  for (std::size_t a = 0; a < frame.agents.size(); ++a) {
    const AgentFrame& agent = frame.agents[a];
    sent[a].agent = agent.id, sent[a].tick = frame.tick, sent[a].lidar = agent.lidar;
    const std::vector<GroundTruthBox> truth = GroundTruth(frame, a, everywhere);
    Rng rng(static_cast<std::uint64_t>(config_.seed) * 0x9E3779B97F4A7C15ull ^
            static_cast<std::uint64_t>(frame.tick * 64 + static_cast<std::int64_t>(a)));
    const double s_r = config_.jitter_deg / kDeg;
    for (const GroundTruthBox& g : truth) {
      if (g.points_per_agent[a] < config_.min_points) continue;
      calib::BoxMeasurement m;
      m.box = {g.center, g.size, g.yaw};
      m.box.center.x() += config_.jitter_m * rng.Gaussian();
      m.box.center.y() += config_.jitter_m * rng.Gaussian();
      m.box.yaw = sim::WrapAngle(m.box.yaw + s_r * rng.Gaussian());
      m.variance = {config_.jitter_m * config_.jitter_m, config_.jitter_m * config_.jitter_m,
                    s_r * s_r};
      m.truth_uid = g.uid;
      sent[a].boxes[0].push_back(m);
    }
    if (detector_ == nullptr) continue;
    for (const Detection& d : detector_->DetectInLidarFrame(agent.cloud, SensorHeight(agent))) {
      calib::BoxMeasurement m;
      m.box = d.box;
      m.variance = d.variance;
      m.score = d.score;
      double best = config_.truth_iou;
      for (const GroundTruthBox& g : truth) {  // identity for measuring only
        const double iou = BevIou(d.box, {g.center, g.size, g.yaw});
        if (iou >= best) best = iou, m.truth_uid = g.uid;
      }
      sent[a].boxes[1].push_back(m);
    }
  }
  return sent;
}

void CalibrationStudy::Process(const std::string& scenario, const CooperativeFrame& frame) {
  if (scenario != scenario_ || (!past_.empty() && past_.back().first >= frame.tick)) {
    past_.clear();  // another run: its history starts afresh
    scenario_ = scenario;
  }
  past_.emplace_back(frame.tick, SentAt(frame));
  while (past_.size() > static_cast<std::size_t>(config_.delay_frames) + 1) past_.pop_front();
  if (frame.history_only || frame.agents.empty()) return;
  // The ego's boxes of now; each sender's of tick t - k, if it was there then.
  if (past_.front().first != frame.tick - config_.delay_frames) return;
  const std::vector<Sent>& now = past_.back().second;
  const std::vector<Sent>& then = past_.front().second;
  std::vector<const Sent*> sent{&now.front()};
  const Sent* ego_then = nullptr;
  for (const Sent& s : then) {
    if (s.agent == now.front().agent) ego_then = &s;
  }
  for (std::size_t a = 1; a < now.size(); ++a) {
    for (const Sent& s : then) {
      if (s.agent == now[a].agent) sent.push_back(&s);
    }
  }
  if (config_.delay_frames == 0 || config_.calibrate_at != calib::CalibrateAt::kCapture)
    ego_then = nullptr;
  Study(scenario, 0, sent, ego_then);
  if (detector_ != nullptr) Study(scenario, 1, sent, ego_then);
}

void CalibrationStudy::Study(const std::string& scenario, int kind,
                             const std::vector<const Sent*>& sent, const Sent* ego_then) {
  static const char* const kKinds[] = {"gt-jitter", "detector"};
  for (const double sigma : config_.sigmas) {
    const sim::Channel channel = NoisyChannel(sigma, config_.seed);
    std::vector<calib::AgentMessage> messages;
    for (std::size_t a = 0; a < sent.size(); ++a) {
      const Sent& s = *sent[a];
      messages.push_back({s.agent, channel.Noisy(s.lidar, s.agent, s.tick, a == 0), s.boxes[kind]});
    }
    // At capture time the ego's message is its own of t - k; the errors are measured at t.
    const sim::PlanarPose ego_now = messages[0].pose;
    sim::PlanarPose ego_believed_then;
    if (ego_then != nullptr) {
      ego_believed_then = channel.Noisy(ego_then->lidar, ego_then->agent, ego_then->tick, true);
      messages[0] = {ego_then->agent, ego_believed_then, ego_then->boxes[kind]};
    }
    const std::vector<calib::BoxMeasurement>& ego_boxes = messages[0].boxes;
    const std::set<int> ego_ids = TruthIds(ego_boxes);
    for (const auto& [name, aligner] : aligners_) {
      const calib::CalibrationResult result = aligner->Calibrate(messages);
      Accumulator& acc = cells_[{scenario, kKinds[kind], sigma, name}];
      acc.milliseconds += result.milliseconds;
      ++acc.calls;
      for (std::size_t j = 1; j < messages.size(); ++j) {
        const calib::AgentCalibration& c = result.agents[j];
        const std::vector<calib::BoxMeasurement>& boxes_j = sent[j]->boxes[kind];
        const sim::PlanarPose corrected =
            ego_then == nullptr ? c.corrected
                                : calib::PoseNow(*aligner, c, ego_believed_then, ego_now,
                                                 ego_then->lidar, sent[0]->lidar);
        const auto [bm, bd] =
            RelativePoseError(ego_now, messages[j].pose, sent[0]->lidar, sent[j]->lidar);
        const auto [am, ad] = RelativePoseError(ego_now, corrected, sent[0]->lidar, sent[j]->lidar);
        acc.before_m.push_back(bm), acc.before_deg.push_back(bd);
        acc.after_m.push_back(am), acc.after_deg.push_back(ad);
        acc.worse += am > bm;
        const bool fell_back = c.fallback != calib::Fallback::kNone;
        acc.fallbacks += fell_back;
        ++acc.senders;
        acc.matches += static_cast<std::int64_t>(c.matches.size());
        acc.correct += CorrectMatches(c, ego_boxes, boxes_j);
        const std::size_t shared = SharedActors(boxes_j, ego_ids);
        acc.co_visible += static_cast<std::int64_t>(shared);
        if (shared >= 3) {
          ++acc.senders_sharing_3;
          acc.fallbacks_sharing_3 += fell_back;
        }
      }
    }
  }
}

std::vector<CalibrationRow> CalibrationStudy::Rows() const {
  std::vector<CalibrationRow> rows;
  for (const auto& [key, acc] : cells_) {
    CalibrationRow r;
    std::tie(r.scenario, r.boxes, r.sigma, r.aligner) = key;
    r.senders = acc.senders;
    r.before_median_m = Percentile(acc.before_m, 0.5),
    r.before_p95_m = Percentile(acc.before_m, 0.95);
    r.after_median_m = Percentile(acc.after_m, 0.5), r.after_p95_m = Percentile(acc.after_m, 0.95);
    r.before_median_deg = Percentile(acc.before_deg, 0.5);
    r.before_p95_deg = Percentile(acc.before_deg, 0.95);
    r.after_median_deg = Percentile(acc.after_deg, 0.5);
    r.after_p95_deg = Percentile(acc.after_deg, 0.95);
    const double n = std::max<std::int64_t>(1, acc.senders);
    r.worse_fraction = acc.worse / n;
    r.fallback_rate = acc.fallbacks / n;
    r.senders_sharing_3 = acc.senders_sharing_3;
    r.fallback_rate_sharing_3 =
        acc.senders_sharing_3 ? static_cast<double>(acc.fallbacks_sharing_3) / acc.senders_sharing_3
                              : 0.0;
    r.precision = acc.matches ? static_cast<double>(acc.correct) / acc.matches : 0.0;
    r.recall = acc.co_visible ? static_cast<double>(acc.correct) / acc.co_visible : 0.0;
    r.milliseconds = acc.calls ? acc.milliseconds / acc.calls : 0.0;
    r.co_visible = acc.co_visible / n;
    rows.push_back(r);
  }
  return rows;
}

std::string CalibrationStudy::Table(const std::vector<CalibrationRow>& rows) {
  std::ostringstream out;
  char line[256];
  std::snprintf(line, sizeof(line),
                "%-12s %-9s %5s %-8s %5s  %-21s %-21s %5s %5s %5s %6s %6s %6s %5s\n", "scenario",
                "boxes", "sigma", "aligner", "pairs", "trans m med/p95 b->a",
                "rot deg med/p95 b->a", "worse", "prec", "recal", "fallbk", "fb>=3", "ms", "covis");
  out << line;
  for (const CalibrationRow& r : rows) {
    char t[40], rot[40];
    std::snprintf(t, sizeof(t), "%.2f/%.2f->%.3f/%.2f", r.before_median_m, r.before_p95_m,
                  r.after_median_m, r.after_p95_m);
    std::snprintf(rot, sizeof(rot), "%.2f/%.2f->%.3f/%.2f", r.before_median_deg, r.before_p95_deg,
                  r.after_median_deg, r.after_p95_deg);
    std::snprintf(line, sizeof(line),
                  "%-12s %-9s %5.2f %-8s %5lld  %-21s %-21s %5.2f %5.2f %5.2f %6.2f %6.2f %6.2f "
                  "%5.1f\n",
                  r.scenario.c_str(), r.boxes.c_str(), r.sigma, r.aligner.c_str(),
                  static_cast<long long>(r.senders), t, rot, r.worse_fraction, r.precision,
                  r.recall, r.fallback_rate, r.fallback_rate_sharing_3, r.milliseconds,
                  r.co_visible);
    out << line;
  }
  return out.str();
}

std::string CalibrationStudy::Json(const std::vector<CalibrationRow>& rows,
                                   const std::string& note) {
  nlohmann::ordered_json array = nlohmann::ordered_json::array();
  for (const CalibrationRow& r : rows) {
    array.push_back({{"scenario", r.scenario},
                     {"boxes", r.boxes},
                     {"sigma", r.sigma},
                     {"aligner", r.aligner},
                     {"senders", r.senders},
                     {"before_median_m", r.before_median_m},
                     {"before_p95_m", r.before_p95_m},
                     {"after_median_m", r.after_median_m},
                     {"after_p95_m", r.after_p95_m},
                     {"before_median_deg", r.before_median_deg},
                     {"before_p95_deg", r.before_p95_deg},
                     {"after_median_deg", r.after_median_deg},
                     {"after_p95_deg", r.after_p95_deg},
                     {"worse_fraction", r.worse_fraction},
                     {"precision", r.precision},
                     {"recall", r.recall},
                     {"fallback_rate", r.fallback_rate},
                     {"senders_sharing_3", r.senders_sharing_3},
                     {"fallback_rate_sharing_3", r.fallback_rate_sharing_3},
                     {"ms_per_ego_frame", r.milliseconds},
                     {"co_visible", r.co_visible}});
  }
  return nlohmann::ordered_json{{"note", note}, {"rows", array}}.dump(1) + "\n";
}

}  // namespace codiff::pipeline
