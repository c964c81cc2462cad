// CooperativeTally: pooling, JSON both ways.
#include "pipeline/cooperative/tally.h"

#include <nlohmann/json.hpp>

#include "sim/base/config_io.h"
#include "sim/base/error.h"

namespace codiff::pipeline {

namespace {

using nlohmann::json;

template <typename T>
void Append(std::vector<T>* to, const std::vector<T>& from) {
  to->insert(to->end(), from.begin(), from.end());
}

void AddReasons(std::map<std::string, int>* to, const std::map<std::string, int>& from) {
  for (const auto& [reason, count] : from) (*to)[reason] += count;
}

json BoxJson(const Box3d& b) {
  return json::array(
      {b.center.x(), b.center.y(), b.center.z(), b.size.x(), b.size.y(), b.size.z(), b.yaw});
}

Box3d BoxFrom(const json& j) {
  if (!j.is_array() || j.size() != 7) throw MakeError("expected [x, y, z, l, w, h, yaw]");
  Box3d b;
  b.center = {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()};
  b.size = {j[3].get<double>(), j[4].get<double>(), j[5].get<double>()};
  b.yaw = j[6].get<double>();
  return b;
}

json FrameJson(const EvalFrame& f) {
  json detections = json::array(), truth = json::array();
  for (const ScoredBox& d : f.detections) detections.push_back({BoxJson(d.box), d.score});
  for (const GtBox& g : f.ground_truth) {
    truth.push_back({BoxJson(g.box), g.visible, g.cls, g.ego_points});
  }
  return {{"id", f.id}, {"detections", detections}, {"truth", truth}};
}

EvalFrame FrameFrom(const json& j) {
  EvalFrame f;
  f.id = j.at("id").get<std::string>();
  for (const json& d : j.at("detections")) f.detections.push_back({BoxFrom(d.at(0)), d.at(1)});
  for (const json& g : j.at("truth")) {
    // Files written before ego_points was recorded hold three fields: the count is unknown.
    const int ego_points = g.size() > 3 ? g.at(3).get<int>() : -1;
    f.ground_truth.push_back(
        {BoxFrom(g.at(0)), g.at(1).get<bool>(), g.at(2).get<std::string>(), ego_points});
  }
  return f;
}

json PoseErrorsJson(const PoseErrors& e) {
  return {{"before_m", e.before_m},         {"before_deg", e.before_deg}, {"after_m", e.after_m},
          {"after_deg", e.after_deg},       {"fallbacks", e.fallbacks},   {"senders", e.senders},
          {"milliseconds", e.milliseconds}, {"calls", e.calls},           {"reasons", e.reasons}};
}

PoseErrors PoseErrorsFrom(const json& j) {
  PoseErrors e;
  j.at("before_m").get_to(e.before_m), j.at("before_deg").get_to(e.before_deg);
  j.at("after_m").get_to(e.after_m), j.at("after_deg").get_to(e.after_deg);
  j.at("fallbacks").get_to(e.fallbacks), j.at("senders").get_to(e.senders);
  j.at("milliseconds").get_to(e.milliseconds), j.at("calls").get_to(e.calls);
  j.at("reasons").get_to(e.reasons);
  return e;
}

json DefenceJson(const DefenceStats& d) {
  return {{"honest", d.honest},
          {"honest_rejected", d.honest_rejected},
          {"attacked", d.attacked},
          {"attacked_rejected", d.attacked_rejected},
          {"honest_boxes_dropped", d.honest_boxes_dropped},
          {"attacked_boxes_dropped", d.attacked_boxes_dropped},
          {"honest_calibrations_refuted", d.honest_calibrations_refuted},
          {"attacked_calibrations_refuted", d.attacked_calibrations_refuted},
          {"honest_reasons", d.honest_reasons},
          {"attacked_reasons", d.attacked_reasons},
          {"honest_refuted", d.honest_refuted},
          {"attacked_refuted", d.attacked_refuted},
          {"honest_points_refuted", d.honest_points_refuted},
          {"attacked_points_refuted", d.attacked_points_refuted}};
}

DefenceStats DefenceFrom(const json& j) {
  DefenceStats d;
  j.at("honest").get_to(d.honest), j.at("honest_rejected").get_to(d.honest_rejected);
  j.at("attacked").get_to(d.attacked), j.at("attacked_rejected").get_to(d.attacked_rejected);
  j.at("honest_boxes_dropped").get_to(d.honest_boxes_dropped);
  j.at("attacked_boxes_dropped").get_to(d.attacked_boxes_dropped);
  j.at("honest_calibrations_refuted").get_to(d.honest_calibrations_refuted);
  j.at("attacked_calibrations_refuted").get_to(d.attacked_calibrations_refuted);
  j.at("honest_reasons").get_to(d.honest_reasons);
  j.at("attacked_reasons").get_to(d.attacked_reasons);
  j.at("honest_refuted").get_to(d.honest_refuted);
  j.at("attacked_refuted").get_to(d.attacked_refuted);
  j.at("honest_points_refuted").get_to(d.honest_points_refuted);
  j.at("attacked_points_refuted").get_to(d.attacked_points_refuted);
  return d;
}

}  // namespace

void PoseErrors::Add(const PoseErrors& from) {
  Append(&before_m, from.before_m), Append(&before_deg, from.before_deg);
  Append(&after_m, from.after_m), Append(&after_deg, from.after_deg);
  fallbacks += from.fallbacks, senders += from.senders;
  milliseconds += from.milliseconds, calls += from.calls;
  AddReasons(&reasons, from.reasons);
}

// Beside PoseErrors::Add, with the same pooling helpers (declared in defence.h).
void DefenceStats::Add(const DefenceStats& from) {
  honest += from.honest, honest_rejected += from.honest_rejected;
  attacked += from.attacked, attacked_rejected += from.attacked_rejected;
  honest_boxes_dropped += from.honest_boxes_dropped;
  attacked_boxes_dropped += from.attacked_boxes_dropped;
  honest_calibrations_refuted += from.honest_calibrations_refuted;
  attacked_calibrations_refuted += from.attacked_calibrations_refuted;
  AddReasons(&honest_reasons, from.honest_reasons);
  AddReasons(&attacked_reasons, from.attacked_reasons);
  Append(&honest_refuted, from.honest_refuted), Append(&attacked_refuted, from.attacked_refuted);
  Append(&honest_points_refuted, from.honest_points_refuted);
  Append(&attacked_points_refuted, from.attacked_points_refuted);
}

void CellCost::Add(const CellCost& c) {
  milliseconds += c.milliseconds, bits += c.bits, age_ms += c.age_ms;
  frames += c.frames, messages += c.messages;
}

void CellTally::Add(const CellTally& other) {
  Append(&frames, other.frames);
  cost.Add(other.cost);
  pose_errors.Add(other.pose_errors);
  defence.Add(other.defence);
  if (failure.empty()) failure = other.failure;
}

CellKey CooperativeTally::Key(const std::string& method, std::optional<calib::AlignerKind> aligner,
                              double noise) const {
  for (std::size_t i = 0; i < noise_levels.size(); ++i) {
    if (noise_levels[i] == noise) return {method, aligner, static_cast<int>(i)};
  }
  throw MakeError("cooperative tally: no noise level ", noise);
}

const CellTally* CooperativeTally::Find(const std::string& method,
                                        std::optional<calib::AlignerKind> aligner,
                                        double noise) const {
  for (std::size_t i = 0; i < noise_levels.size(); ++i) {
    if (noise_levels[i] != noise) continue;
    const auto it = cells.find({method, aligner, static_cast<int>(i)});
    return it == cells.end() ? nullptr : &it->second;
  }
  return nullptr;
}

void CooperativeTally::Merge(const CooperativeTally& other, const std::string& source) {
  for (const std::string& e : other.episodes) {
    if (episodes.count(e)) throw MakeError(source, ": episode '", e, "' is pooled twice");
  }
  if (other.episodes.empty() || (episodes.empty() && frames > 0)) {
    throw MakeError(source,
                    ": only tallies of named episodes pool (CooperativeRunner::BeginEpisode)");
  }
  const bool first = cells.empty() && frames == 0;
  if (first) noise_levels = other.noise_levels;
  std::set<CellKey> mine, theirs;
  for (const auto& [key, cell] : cells) mine.insert(key);
  for (const auto& [key, cell] : other.cells) theirs.insert(key);
  if (!first && (mine != theirs || noise_levels != other.noise_levels)) {
    throw MakeError(source,
                    ": other cells (methods x aligners x noise levels) than the "
                    "tallies pooled before it");
  }
  for (const auto& [key, cell] : other.cells) cells[key].Add(cell);
  frames += other.frames;
  episodes.insert(other.episodes.begin(), other.episodes.end());
}

namespace {

// A cell's key as JSON states it: its method, aligner ("-" for ego-only) and σ.
json KeyJson(const CooperativeTally& tally, const CellKey& key) {
  return {{"method", key.method},
          {"aligner", key.aligner ? config::NameOf(*key.aligner) : "-"},
          {"noise", tally.NoiseOf(key)}};
}

CellKey KeyFrom(const json& j, const CooperativeTally& tally) {
  const std::string aligner = j.at("aligner").get<std::string>();
  std::optional<calib::AlignerKind> kind;
  if (aligner != "-") kind = config::ParseEnum<calib::AlignerKind>(aligner, "'aligner'");
  return tally.Key(j.at("method").get<std::string>(), kind, j.at("noise").get<double>());
}

}  // namespace

std::string TallyJson(const CooperativeTally& tally) {
  json cells = json::array(), levels = json::array();
  for (const auto& [key, cell] : tally.cells) {
    json frames_json = json::array();
    for (const EvalFrame& f : cell.frames) frames_json.push_back(FrameJson(f));
    json c = KeyJson(tally, key);
    c["frames"] = frames_json;
    c["cost"] = {{"milliseconds", cell.cost.milliseconds},
                 {"bits", cell.cost.bits},
                 {"age_ms", cell.cost.age_ms},
                 {"frames", cell.cost.frames},
                 {"messages", cell.cost.messages}};
    c["pose_errors"] = PoseErrorsJson(cell.pose_errors);
    c["defence"] = DefenceJson(cell.defence);
    if (!cell.failure.empty()) c["failure"] = cell.failure;
    cells.push_back(c);
  }
  return json{{"frames", tally.frames},
              {"episodes", tally.episodes},
              {"noise_levels", tally.noise_levels},
              {"cells", cells}}
             .dump() +
         "\n";
}

CooperativeTally ReadTallyJson(const std::string& text, const std::string& source) {
  CooperativeTally tally;
  try {
    const json j = json::parse(text);
    j.at("frames").get_to(tally.frames);
    j.at("episodes").get_to(tally.episodes);
    j.at("noise_levels").get_to(tally.noise_levels);
    for (const json& c : j.at("cells")) {
      CellTally& cell = tally.cells[KeyFrom(c, tally)];
      for (const json& f : c.at("frames")) cell.frames.push_back(FrameFrom(f));
      const json& k = c.at("cost");
      k.at("milliseconds").get_to(cell.cost.milliseconds), k.at("bits").get_to(cell.cost.bits);
      k.at("frames").get_to(cell.cost.frames), k.at("messages").get_to(cell.cost.messages);
      k.at("age_ms").get_to(cell.cost.age_ms);
      cell.pose_errors = PoseErrorsFrom(c.at("pose_errors"));
      cell.defence = DefenceFrom(c.at("defence"));
      if (c.contains("failure")) c.at("failure").get_to(cell.failure);
    }
  } catch (const json::exception& e) {
    throw MakeError(source, ": not a cooperative tally (", e.what(), ")");
  } catch (const Error& e) {
    throw MakeError(source, ": not a cooperative tally (", e.what(), ")");
  }
  return tally;
}

}  // namespace codiff::pipeline
