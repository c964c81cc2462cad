#include "pipeline/opencood_results.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>

#include "pipeline/ground_truth.h"
#include "pipeline/npy.h"
#include "pipeline/opv2v.h"
#include "sim/base/error.h"
#include "sim/sumo_convert.h"
#include "sim/world_state.h"

namespace codiff::pipeline {

namespace {

namespace fs = std::filesystem;

// OpenCOOD's corner template (boxes_to_corners_3d), in units of the half sizes.
constexpr int kTemplate[8][3] = {{1, -1, -1}, {1, 1, -1}, {-1, 1, -1}, {-1, -1, -1},
                                 {1, -1, 1},  {1, 1, 1},  {-1, 1, 1},  {-1, -1, 1}};

// The names of the folders (or, with `files`, regular files) in `dir`, sorted as Python sorts
// strings (byte order for UTF-8).
std::vector<std::string> SortedNames(const std::string& dir, bool files) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (files ? entry.is_regular_file() : entry.is_directory()) {
      names.push_back(entry.path().filename().string());
    }
  }
  std::sort(names.begin(), names.end());
  return names;
}

// The integer of an agent folder's name, as Python's int() reads it.
int AgentId(const std::string& name, const std::string& path) {
  char* end = nullptr;
  const long id = std::strtol(name.c_str(), &end, 10);
  if (name.empty() || *end != '\0' || id < std::numeric_limits<int>::min() ||
      id > std::numeric_limits<int>::max()) {
    throw MakeError(path, ": agent folders must be named by integer id (OpenCOOD reads int())");
  }
  return static_cast<int>(id);
}

// The timestamps of an agent folder as extract_timestamps has them: the .yaml files without
// "additional" in the name, sorted, with ".yaml" taken out.
std::vector<std::string> Timestamps(const std::string& agent_dir) {
  std::vector<std::string> stamps;
  for (const std::string& name : SortedNames(agent_dir, true)) {
    const std::string suffix = ".yaml";
    const bool yaml = name.size() >= suffix.size() &&
                      name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0;
    if (!yaml || name.find("additional") != std::string::npos) continue;
    std::string stamp = name;
    for (std::size_t at; (at = stamp.find(suffix)) != std::string::npos;) stamp.erase(at, 5);
    stamps.push_back(stamp);
  }
  return stamps;
}

// The files of the npy folder by sample index.
struct SampleFiles {
  std::string pred, gt, score;
};

std::map<std::size_t, SampleFiles> ListNpyFiles(const std::string& npy_dir) {
  if (!fs::is_directory(npy_dir)) throw MakeError(npy_dir, ": not a folder");
  std::map<std::size_t, SampleFiles> files;
  for (const std::string& name : SortedNames(npy_dir, true)) {
    std::size_t digits = 0;
    while (digits < name.size() && digits < 9 && name[digits] >= '0' && name[digits] <= '9') {
      ++digits;
    }
    if (digits == 0 || digits == name.size()) continue;
    const std::size_t index = std::stoul(name.substr(0, digits));
    const std::string kind = name.substr(digits);
    SampleFiles& f = files[index];
    std::string* slot = kind == "_pred.npy"                               ? &f.pred
                        : kind == "_gt.npy" || kind == "_gt.npy_test.npy" ? &f.gt
                        : kind == "_score.npy"                            ? &f.score
                                                                          : nullptr;
    if (slot == nullptr) continue;  // %04d_pcd.npy and anything else
    if (!slot->empty()) {
      throw MakeError(npy_dir, "/", name, ": sample ", index, " already has ", *slot,
                      ": one file per sample and kind");
    }
    *slot = npy_dir + "/" + name;
  }
  for (auto it = files.begin(); it != files.end();) {
    it = it->second.pred.empty() && it->second.gt.empty() && it->second.score.empty()
             ? files.erase(it)
             : std::next(it);
  }
  return files;
}

// The corners of an N x 8 x 3 file.
NpyArray ReadCorners(const std::string& path) {
  NpyArray a = ReadNpy(path);
  RequireShape(a, {-1, 8, 3}, "N x 8 x 3 box corners (OpenCOOD's boxes_to_corners_3d)", path);
  RequireFinite(a, path);
  return a;
}

// The largest distance between corresponding corners.
double CornerDistance(const double* corners, const std::array<Eigen::Vector3d, 8>& other) {
  double worst = 0.0;
  for (int k = 0; k < 8; ++k) {
    worst = std::max(
        worst, (Eigen::Vector3d(corners[3 * k], corners[3 * k + 1], corners[3 * k + 2]) - other[k])
                   .norm());
  }
  return worst;
}

// The testbed's boxes of one sample: the ground truth that is scored, and what OpenCOOD's
// ground truth may hold (that, and the ego's own vehicle, which partners' files list).
struct Truth {
  std::vector<GtBox> scored;
  std::vector<Box3d> candidates;  ///< scored's boxes, then the ego's own when it is a vehicle
};

Truth TestbedTruth(const CooperativeFrame& frame, std::size_t ego, double comm_range) {
  Truth t;
  for (const GroundTruthBox& b : GroundTruth(frame, ego, sim::EvaluationConfig{}, comm_range)) {
    t.scored.push_back({{b.center, b.size, b.yaw},
                        b.visible,
                        sim::ActorClassName(b.cls),
                        b.points_per_agent.at(ego)});
    t.candidates.push_back(t.scored.back().box);
  }
  const AgentFrame& agent = frame.agents[ego];
  for (const sim::Actor& actor : frame.actors) {
    if (actor.uid != agent.actor_uid || agent.actor_uid < 0) continue;
    const Eigen::Isometry3d X_L_W = agent.lidar.ToIsometry().inverse();
    t.candidates.push_back(
        {X_L_W * actor.center, actor.size, sim::WrapAngle(actor.yaw - agent.lidar.yaw)});
  }
  return t;
}

// Matches every box of OpenCOOD's ground truth to its own testbed box; counts into `results`.
// @throws codiff::Error naming the file and sample for a box with none.
void CheckGroundTruth(const OpenCoodSample& sample, const std::string& path, const NpyArray& gt,
                      const Truth& truth, const OpenCoodOptions& options,
                      OpenCoodResults* results) {
  std::vector<std::array<Eigen::Vector3d, 8>> corners;
  for (const Box3d& b : truth.candidates) corners.push_back(OpenCoodCorners(b));
  std::vector<bool> taken(corners.size(), false);
  const std::size_t ego_candidate = truth.scored.size();
  for (std::size_t i = 0; i < gt.shape[0]; ++i) {
    const double* c = &gt.data[24 * i];
    double best = std::numeric_limits<double>::infinity();
    std::size_t best_index = corners.size();
    for (std::size_t k = 0; k < corners.size(); ++k) {
      const double d = CornerDistance(c, corners[k]);
      if (!taken[k] && d < best) best = d, best_index = k;
    }
    if (best > options.gt_tolerance) {
      char at[96];
      std::snprintf(at, sizeof(at), "(%.2f, %.2f)", (c[0] + c[6]) / 2, (c[1] + c[7]) / 2);
      throw MakeError(path, ": ", sample.Describe(), ": ground-truth box ", i, " centred near ", at,
                      " (OpenCOOD's frame) is no box of the testbed's ground truth of that frame",
                      corners.empty() ? std::string(" (which has none)")
                                      : " (the nearest is " + std::to_string(best) + " m off)",
                      ": these files are not OpenCOOD's order of this split, or the frame "
                      "conventions differ");
    }
    taken[best_index] = true;
    results->max_deviation = std::max(results->max_deviation, best);
    ++results->gt_boxes;
    results->ego_boxes += best_index == ego_candidate ? 1 : 0;
  }
  for (std::size_t k = 0; k < truth.scored.size(); ++k) {
    results->not_in_opencood_gt += !taken[k] && truth.scored[k].visible ? 1 : 0;
  }
}

// The detections of one sample: its pred file's boxes, scored by its score file or 1.
std::vector<ScoredBox> Detections(const OpenCoodSample& sample, const SampleFiles& files) {
  const NpyArray pred = ReadCorners(files.pred);
  std::optional<NpyArray> scores;
  if (!files.score.empty()) {
    scores = ReadNpy(files.score);
    RequireShape(*scores, {static_cast<long long>(pred.shape[0])},
                 "N = " + std::to_string(pred.shape[0]) + " scores, one per box of " + files.pred,
                 files.score);
    RequireFinite(*scores, files.score);
  }
  std::vector<ScoredBox> boxes;
  for (std::size_t i = 0; i < pred.shape[0]; ++i) {
    const std::string where = files.pred + ": " + sample.Describe() + ": box " + std::to_string(i);
    boxes.push_back(
        {BoxFromOpenCoodCorners(&pred.data[24 * i], where), scores ? scores->data[i] : 1.0});
  }
  return boxes;
}

// Every sample has its pred and gt file, none is beyond the dataset, and scores are beside all
// pred files or none. @returns whether they are.
bool CheckFiles(const std::string& npy_dir, const std::string& split_dir,
                const std::vector<OpenCoodSample>& samples,
                const std::map<std::size_t, SampleFiles>& files, const OpenCoodOptions& options) {
  if (!files.empty() && files.rbegin()->first >= samples.size()) {
    throw MakeError(npy_dir, ": files of sample ", files.rbegin()->first,
                    ", but OpenCOOD's loader ", "finds ", samples.size(), " samples in ", split_dir,
                    ": results of another split or dataset?");
  }
  std::size_t with_score = 0;
  for (const OpenCoodSample& s : samples) {
    const auto it = files.find(s.index);
    char name[32];
    std::snprintf(name, sizeof(name), "%04zu", s.index);
    if (it == files.end() || it->second.pred.empty()) {
      throw MakeError(npy_dir, "/", name, "_pred.npy: missing (", s.Describe(), "; OpenCOOD's ",
                      "loader finds ", samples.size(), " samples in ", split_dir, ")");
    }
    if (it->second.gt.empty()) {
      throw MakeError(npy_dir, "/", name, "_gt.npy: missing (", s.Describe(),
                      "): the ground truth OpenCOOD saved checks the sample order");
    }
    with_score += it->second.score.empty() ? 0 : 1;
  }
  if (with_score > 0 && with_score < samples.size()) {
    for (const OpenCoodSample& s : samples) {
      if (!files.at(s.index).score.empty()) continue;
      throw MakeError(files.at(s.index).pred, ": no _score.npy beside it, while ", with_score,
                      " samples have theirs: a run of another OpenCOOD?");
    }
  }
  if (with_score == 0 && !options.allow_unscored) {
    throw MakeError(npy_dir,
                    ": no %04d_score.npy files (OpenCOOD saves none): global sorting ranks the "
                    "boxes of all samples by score; add the line of docs/opencood.md to "
                    "inference.py, or use --sorting local (each file lists its boxes by "
                    "descending score)");
  }
  return with_score > 0;
}

}  // namespace

std::string OpenCoodSample::Describe() const {
  return "sample " + std::to_string(index) + " (" + scenario + ", ego " + std::to_string(ego) +
         ", " + stamp + ")";
}

std::vector<OpenCoodSample> OpenCoodSamples(const std::string& split_dir) {
  if (!fs::is_directory(split_dir)) throw MakeError(split_dir, ": not a folder");
  std::vector<OpenCoodSample> samples;
  for (const std::string& scenario : SortedNames(split_dir, false)) {
    const std::string dir = split_dir + "/" + scenario;
    std::vector<std::string> agents = SortedNames(dir, false);
    if (agents.empty()) {
      throw MakeError(dir, ": no agent folders (OpenCOOD takes every folder of the split for a ",
                      "scenario)");
    }
    // RSUs have negative ids; OpenCOOD moves the first folder to the end when it is one.
    if (AgentId(agents[0], dir + "/" + agents[0]) < 0) {
      std::rotate(agents.begin(), agents.begin() + 1, agents.end());
    }
    const int ego = AgentId(agents[0], dir + "/" + agents[0]);
    for (const std::string& stamp : Timestamps(dir + "/" + agents[0])) {
      samples.push_back({samples.size(), scenario, ego, stamp});
    }
  }
  return samples;
}

std::array<Eigen::Vector3d, 8> OpenCoodCorners(const Box3d& box) {
  // In OpenCOOD's frame the box is at (x, -y, z) with heading -yaw.
  const double c = std::cos(-box.yaw), s = std::sin(-box.yaw);
  std::array<Eigen::Vector3d, 8> corners;
  for (int k = 0; k < 8; ++k) {
    const double u = kTemplate[k][0] * box.size.x() / 2, v = kTemplate[k][1] * box.size.y() / 2;
    corners[k] = {box.center.x() + c * u - s * v, -box.center.y() + s * u + c * v,
                  box.center.z() + kTemplate[k][2] * box.size.z() / 2};
  }
  return corners;
}

Box3d BoxFromOpenCoodCorners(const double* corners, const std::string& where) {
  std::array<Eigen::Vector3d, 8> p;
  for (int k = 0; k < 8; ++k) {
    p[k] = {corners[3 * k], -corners[3 * k + 1], corners[3 * k + 2]};  // into codiff's frame
  }
  auto mean = [&p](std::initializer_list<int> ks) {
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (const int k : ks) m += p[k];
    return Eigen::Vector3d(m / static_cast<double>(ks.size()));
  };
  const Eigen::Vector2d front = (mean({0, 1, 4, 5}) - mean({2, 3, 6, 7})).head<2>();
  // OpenCOOD's -w/2 side (0, 3, 4, 7) is its right, y being right: codiff's left.
  const Eigen::Vector2d left = (mean({0, 3, 4, 7}) - mean({1, 2, 5, 6})).head<2>();
  const double height = mean({4, 5, 6, 7}).z() - mean({0, 1, 2, 3}).z();
  const double cross = front.x() * left.y() - front.y() * left.x();
  if (cross < -1e-3 * front.norm() * left.norm()) {
    throw MakeError(where, ": corners of the other handedness (corners 0, 3 lie right of the ",
                    "front edge 0-1 in codiff's frame, left of it in OpenCOOD's: expected ",
                    "boxes_to_corners_3d's order in OpenCOOD's frame, y right)");
  }
  if (height < -1e-6) {
    throw MakeError(where, ": corners 4-7 lie below corners 0-3: expected boxes_to_corners_3d's ",
                    "order (0-3 the bottom)");
  }
  return {mean({0, 1, 2, 3, 4, 5, 6, 7}),
          {front.norm(), left.norm(), std::max(height, 0.0)},
          std::atan2(front.y(), front.x())};
}

OpenCoodResults ReadOpenCoodResults(const std::string& npy_dir, const std::string& split_dir,
                                    const OpenCoodOptions& options) {
  OpenCoodResults results;
  results.gt_tolerance = options.gt_tolerance;
  results.samples = OpenCoodSamples(split_dir);
  if (results.samples.empty()) throw MakeError(split_dir, ": OpenCOOD's loader finds no samples");
  const std::map<std::size_t, SampleFiles> files = ListNpyFiles(npy_dir);
  results.scored = CheckFiles(npy_dir, split_dir, results.samples, files, options);
  for (std::size_t i = 0; i < results.samples.size();) {
    // One scenario at a time: its frames (points included) are read whole.
    const std::string scenario = results.samples[i].scenario;
    const std::vector<CooperativeFrame> frames = ReadOpv2vScenario(split_dir + "/" + scenario);
    ++results.scenarios;
    for (; i < results.samples.size() && results.samples[i].scenario == scenario; ++i) {
      const OpenCoodSample& sample = results.samples[i];
      const std::int64_t tick = std::strtoll(sample.stamp.c_str(), nullptr, 10);
      const auto frame = std::find_if(frames.begin(), frames.end(),
                                      [tick](const CooperativeFrame& f) { return f.tick == tick; });
      if (frame == frames.end()) {
        throw MakeError(split_dir, "/", scenario, ": no frame ", sample.stamp, " for ",
                        sample.Describe());
      }
      const std::size_t ego = frame->IndexOfAgent(sample.ego, sample.Describe());
      const Truth truth = TestbedTruth(*frame, ego, options.comm_range);
      const SampleFiles& f = files.at(sample.index);
      CheckGroundTruth(sample, f.gt, ReadCorners(f.gt), truth, options, &results);
      results.frames.push_back(
          {scenario + ":" + sample.stamp, Detections(sample, f), truth.scored});
    }
  }
  if (results.gt_boxes == 0) {
    throw MakeError(npy_dir, ": no sample's ground truth holds a box: the check of the sample ",
                    "order has nothing to compare (a dataset without vehicles near the egos?)");
  }
  return results;
}

std::string OpenCoodResults::Summary(const std::string& npy_dir,
                                     const std::string& split_dir) const {
  char line[512];
  std::string text;
  std::snprintf(line, sizeof(line), "OpenCOOD results %s on %s: %zu samples of %zu scenarios, %s\n",
                npy_dir.c_str(), split_dir.c_str(), samples.size(), scenarios,
                scored ? "scored (%04d_score.npy)"
                       : "unscored: each sample's boxes ranked in file order, every score 1");
  text += line;
  std::snprintf(line, sizeof(line),
                "ground-truth check: all %zu boxes of OpenCOOD's gt files are the testbed's boxes "
                "of the mapped frames (largest corner deviation %.1e m; %zu are the ego's own "
                "vehicle, not scored)\n",
                gt_boxes, max_deviation, ego_boxes);
  text += line;
  std::snprintf(line, sizeof(line),
                "scored against the testbed's ground truth: %zu visible boxes are not in "
                "OpenCOOD's gt files (e.g. vehicles taller than its z range [-3, 1] m)\n",
                not_in_opencood_gt);
  return text + line;
}

namespace {

// Each sample's frame, by index: the mapping, for anyone to audit.
nlohmann::ordered_json SampleFrames(const std::vector<OpenCoodSample>& samples) {
  nlohmann::ordered_json list = nlohmann::ordered_json::array();
  for (const OpenCoodSample& s : samples) {
    list.push_back(
        {{"index", s.index}, {"scenario", s.scenario}, {"ego", s.ego}, {"stamp", s.stamp}});
  }
  return list;
}

}  // namespace

nlohmann::ordered_json OpenCoodResults::Json(const std::string& npy_dir,
                                             const std::string& split_dir) const {
  return {{"npy_dir", npy_dir},
          {"split_dir", split_dir},
          {"samples", samples.size()},
          {"scenarios", scenarios},
          {"scored", scored},
          {"gt_check",
           {{"boxes", gt_boxes},
            {"ego_vehicle_boxes", ego_boxes},
            {"max_corner_deviation_m", max_deviation},
            {"tolerance_m", gt_tolerance}}},
          {"visible_boxes_not_in_opencood_gt", not_in_opencood_gt},
          {"sample_frames", SampleFrames(samples)}};
}

}  // namespace codiff::pipeline
