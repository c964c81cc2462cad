#include "pipeline/detector/detector.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "pipeline/detector/network.h"
#include "pipeline/detector/nms.h"
#include "pipeline/ground_truth.h"
#include "pipeline/statistics.h"
#include "sim/error.h"

namespace codiff::pipeline {

namespace fs = std::filesystem;

DetectorSample MakeSample(const lidar::PointCloud& cloud, double sensor_height) {
  DetectorSample s;
  s.x = cloud.x;
  s.y = cloud.y;
  s.z = cloud.z;
  s.intensity = cloud.intensity;
  const float h = static_cast<float>(sensor_height);
  for (float& z : s.z) z += h;
  return s;
}

double SensorHeight(const AgentFrame& agent) { return agent.lidar.position.z(); }

DetectorSample MakeTrainingSample(const CooperativeFrame& frame, std::size_t agent_index,
                                  const DetectorConfig& config) {
  const AgentFrame& agent = frame.agents.at(agent_index);
  const double h = SensorHeight(agent);
  DetectorSample s = MakeSample(agent.cloud, h);
  sim::EvaluationConfig in_grid;
  in_grid.range = {config.grid.x_min, config.grid.y_min, -1e9,
                   config.grid.x_max, config.grid.y_max, 1e9};
  for (const GroundTruthBox& g : GroundTruth(frame, agent_index, in_grid)) {
    TrainingBox t;
    t.box.center = g.center + Eigen::Vector3d(0, 0, h);
    t.box.size = g.size;
    t.box.yaw = g.yaw;
    t.points = g.points_per_agent[agent_index];
    if (t.points > 0) s.boxes.push_back(t);
  }
  return s;
}

void SetDetectorThreads(int threads) {
  if (threads >= 1) torch::set_num_threads(threads);
}

UncertaintyCoverage MeasureCoverage(const std::vector<std::vector<Detection>>& detections,
                                    const std::vector<std::vector<Box3d>>& ground_truth,
                                    double iou) {
  UncertaintyCoverage c;
  std::int64_t centre_hits = 0, yaw_hits = 0;
  std::vector<double> errors, sigmas;
  for (std::size_t f = 0; f < detections.size() && f < ground_truth.size(); ++f) {
    std::vector<bool> used(ground_truth[f].size(), false);
    for (const Detection& d : detections[f]) {  // by descending score, as the evaluator
      double best = iou;
      int match = -1;
      for (std::size_t g = 0; g < ground_truth[f].size(); ++g) {
        const double v = used[g] ? 0.0 : BevIou(d.box, ground_truth[f][g]);
        if (v >= best) best = v, match = static_cast<int>(g);
      }
      if (match < 0) continue;
      used[match] = true;
      const Box3d& g = ground_truth[f][match];
      ++c.matched;
      for (int axis = 0; axis < 2; ++axis) {
        const double e = std::abs(d.box.center[axis] - g.center[axis]);
        const double s = std::sqrt(d.variance[axis]);
        centre_hits += e <= s;
        errors.push_back(e);
        sigmas.push_back(s);
      }
      const double yaw_error = std::abs(std::remainder(d.box.yaw - g.yaw, M_PI));
      yaw_hits += yaw_error <= std::sqrt(d.variance[2]);
    }
  }
  if (c.matched == 0) return c;
  c.centre_within_1sigma = static_cast<double>(centre_hits) / (2.0 * c.matched);
  c.yaw_within_1sigma = static_cast<double>(yaw_hits) / c.matched;
  c.median_centre_error = Percentile(errors, 0.5);
  c.median_centre_sigma = Percentile(sigmas, 0.5);
  return c;
}

Detector::Detector(const DetectorConfig& config, std::uint64_t seed) {
  config.Validate("detector config");
  torch::manual_seed(seed);
  state_ = std::make_unique<detail::DetectorState>(config);
  state_->net->eval();
}

Detector::~Detector() = default;
Detector::Detector(Detector&&) noexcept = default;
Detector& Detector::operator=(Detector&&) noexcept = default;

const DetectorConfig& Detector::config() const { return state_->config; }

std::int64_t Detector::parameter_count() const {
  std::int64_t n = 0;
  for (const torch::Tensor& p : state_->net->parameters()) n += p.numel();
  return n;
}

void Detector::Save(const std::string& path) const { detail::SaveArchive(*state_, path); }

Detector Detector::Load(const std::string& path) {
  if (fs::is_directory(path)) throw MakeError(path, ": is a folder, expected a weights file (.pt)");
  if (!fs::is_regular_file(path)) throw MakeError(path, ": no such weights file");
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(path);
  } catch (const c10::Error& e) {
    throw MakeError(path, ": not a readable weights file (corrupt or truncated)");
  }
  Detector detector(ParseDetectorConfig(detail::ReadArchiveConfig(archive, path, "weights"),
                                        path + " (codiff_config)"));
  try {
    detector.state_->net->load(archive);
  } catch (const c10::Error& e) {
    throw MakeError(path, ": weights do not fit the architecture of their config: ",
                    e.what_without_backtrace());
  }
  detail::CheckStateDigest(archive, *detector.state_, path, "weights");
  detector.state_->net->eval();
  return detector;
}

std::vector<Detection> Detector::Detect(const lidar::PointCloud& cloud,
                                        double sensor_height) const {
  std::vector<Detection> boxes = Detect(MakeSample(cloud, sensor_height));
  for (Detection& d : boxes) d.box.center.z() -= sensor_height;
  return boxes;
}

std::vector<Detection> Detector::Detect(const DetectorSample& sample, int max_pillars) const {
  const DetectorConfig& c = state_->config;
  GridConfig grid = c.grid;
  if (max_pillars > 0) grid.max_pillars = max_pillars;
  PillarBatch batch;
  Pillarizer(grid).Run(sample.x.data(), sample.y.data(), sample.z.data(), sample.intensity.data(),
                       sample.x.size(), &batch);
  if (batch.pillars == 0) return {};
  torch::NoGradGuard no_grad;
  const detail::HeadOutput out = state_->net->forward(
      detail::ToTensors({&batch}, static_cast<std::int64_t>(c.grid.nx()) * c.grid.ny()));
  const torch::Tensor scores = torch::sigmoid(out.cls[0]).contiguous();
  const torch::Tensor box = out.box[0].contiguous();
  const torch::Tensor dir = out.direction[0].argmax(1).contiguous();
  const torch::Tensor log_var = out.log_var[0].contiguous();
  const float* s = scores.data_ptr<float>();

  // Candidates above the threshold, best pre_nms_top of them, then rotated NMS.
  std::vector<int> candidates;
  for (int k = 0; k < state_->anchors.count; ++k) {
    if (s[k] >= c.postprocess.score_threshold) candidates.push_back(k);
  }
  const std::size_t top = std::min<std::size_t>(candidates.size(), c.postprocess.pre_nms_top);
  std::partial_sort(candidates.begin(), candidates.begin() + static_cast<std::ptrdiff_t>(top),
                    candidates.end(), [s](int a, int b) { return s[a] > s[b]; });
  candidates.resize(top);
  std::vector<Box3d> decoded;
  std::vector<float> candidate_scores;
  for (const int k : candidates) {
    decoded.push_back(DecodeBox(box.data_ptr<float>() + static_cast<std::ptrdiff_t>(k) * kBoxCode,
                                state_->anchors.boxes[k],
                                static_cast<int>(dir.data_ptr<std::int64_t>()[k])));
    candidate_scores.push_back(s[k]);
  }
  std::vector<Detection> detections;
  for (const int i :
       RotatedNms(decoded, candidate_scores, c.postprocess.nms_iou, c.postprocess.max_detections)) {
    const int k = candidates[i];
    const Box3d& anchor = state_->anchors.boxes[k];
    const double diag2 = anchor.size.head<2>().squaredNorm();
    const float* v = log_var.data_ptr<float>() + static_cast<std::ptrdiff_t>(k) * 3;
    Detection d;
    d.box = decoded[i];
    d.score = candidate_scores[i];
    d.variance = {std::exp(v[0]) * diag2, std::exp(v[1]) * diag2, std::exp(v[2])};
    detections.push_back(d);
  }
  return detections;
}

}  // namespace codiff::pipeline
