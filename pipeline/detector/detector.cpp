#include "pipeline/detector/detector.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <optional>

#include "pipeline/detector/network.h"
#include "pipeline/detector/nms.h"
#include "pipeline/ground_truth.h"
#include "pipeline/statistics.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"

namespace codiff::pipeline {

namespace fs = std::filesystem;

void MapPlanarPoints(const Eigen::Matrix2f& A, const Eigen::Vector2f& t, std::vector<float>* x,
                     std::vector<float>* y) {
  if (x->size() != y->size()) {
    throw MakeError("planar points: ", x->size(), " x values but ", y->size(), " y values");
  }
  for (std::size_t i = 0; i < x->size(); ++i) {
    const float px = (*x)[i], py = (*y)[i];
    (*x)[i] = A(0, 0) * px + A(0, 1) * py + t.x();
    (*y)[i] = A(1, 0) * px + A(1, 1) * py + t.y();
  }
}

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

void RequireKnownClasses(const DetectorConfig& config, const sim::Scenario& scenario,
                         const std::string& weights) {
  const sim::VehicleMix& mix = scenario.demand.mix;
  const std::pair<double, sim::ActorClass> shares[] = {
      {mix.passenger, sim::ActorClass::kCar},         {mix.van, sim::ActorClass::kVan},
      {mix.truck, sim::ActorClass::kTruck},           {mix.bus, sim::ActorClass::kBus},
      {mix.motorcycle, sim::ActorClass::kMotorcycle}, {mix.bicycle, sim::ActorClass::kBicycle}};
  for (const auto& [share, cls] : shares) {
    if (share > 0 && config.head.GroupOf(cls) < 0) {
      throw MakeError(scenario.source_file, ": demand.mix spawns class '", sim::ActorClassName(cls),
                      "', which no class group of the detector in ", weights,
                      " knows (head.groups); retrain with it or set its share to 0");
    }
  }
}

double SensorHeight(const AgentFrame& agent) { return agent.lidar.position.z(); }

void GroundToLidar(double sensor_height, std::vector<Detection>* boxes) {
  for (Detection& d : *boxes) d.box.center.z() -= sensor_height;
}

std::vector<TrainingBox> TrainingBoxes(const CooperativeFrame& frame, std::size_t agent_index,
                                       const DetectorConfig& config,
                                       const std::vector<bool>& counted) {
  const double h = SensorHeight(frame.agents.at(agent_index));
  sim::EvaluationConfig in_grid;
  in_grid.range = {config.grid.x_min, config.grid.y_min, -1e9,
                   config.grid.x_max, config.grid.y_max, 1e9};
  std::vector<TrainingBox> boxes;
  for (const GroundTruthBox& g : GroundTruth(frame, agent_index, in_grid)) {
    TrainingBox t;
    t.box.center = g.center + Eigen::Vector3d(0, 0, h);
    t.box.size = g.size;
    t.box.yaw = g.yaw;
    t.cls = g.cls;
    for (std::size_t a = 0; a < frame.agents.size() && a < counted.size(); ++a) {
      if (counted[a]) t.points += g.points_per_agent[a];
    }
    if (t.points > 0) boxes.push_back(t);
  }
  return boxes;
}

DetectorSample MakeTrainingSample(const CooperativeFrame& frame, std::size_t agent_index,
                                  const DetectorConfig& config) {
  const AgentFrame& agent = frame.agents.at(agent_index);
  DetectorSample s = MakeSample(agent.cloud, SensorHeight(agent));
  std::vector<bool> counted(frame.agents.size(), false);
  counted[agent_index] = true;
  s.boxes = TrainingBoxes(frame, agent_index, config, counted);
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
      const double yaw_error = std::abs(std::remainder(d.box.yaw - g.yaw, 2 * M_PI));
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

struct Detector::State {
  DetectorConfig config;
  net::PointPillarsNet net{nullptr};

  explicit State(const DetectorConfig& c) : config(c), net(c) {}
};

Detector::Detector(const DetectorConfig& config, std::uint64_t seed) {
  config.Validate("detector config");
  torch::manual_seed(seed);
  state_ = std::make_unique<State>(config);
  state_->net->eval();
}

Detector::~Detector() = default;
Detector::Detector(Detector&&) noexcept = default;
Detector& Detector::operator=(Detector&&) noexcept = default;

void Detector::CopyWeightsFrom(const Detector& other, const std::string& source) {
  const DetectorConfig& mine = state_->config;
  DetectorConfig theirs = other.config();
  theirs.grid.max_pillars = mine.grid.max_pillars;
  auto same = [](auto a, auto b) {
    return config::YamlWriter::WriteStruct(a) == config::YamlWriter::WriteStruct(b);
  };
  const char* differing = !same(theirs.grid, mine.grid)         ? "grid"
                          : !same(theirs.network, mine.network) ? "network"
                          : !same(theirs.head, mine.head)       ? "head"
                                                                : nullptr;
  if (differing != nullptr) {
    throw MakeError(source, ": its '", differing,
                    "' settings differ from the detector being trained (only grid.max_pillars, "
                    "loss and postprocess may differ)");
  }
  torch::NoGradGuard no_grad;
  // Attached layers (a fusion method's, the TCM's) keep their initial values when the source
  // lacks them (a detector starting a fine-tune) or has them in another shape (a TCM variant of
  // another condition mode or compression rate); every other layer is the source's.
  auto copy = [this, &source](const auto& into, const auto& from) {
    for (auto& item : into) {
      const torch::Tensor* t = from.find(item.key());
      const bool fusion = state_->net->IsAttached(item.key());
      if (t != nullptr && t->sizes() == item.value().sizes()) {
        item.value().copy_(*t);
      } else if (!fusion) {
        throw MakeError(source, ": has no '", item.key(), "'",
                        t != nullptr ? " of the detector's shape" : "");
      }
    }
  };
  copy(state_->net->named_parameters(), other.state_->net->named_parameters());
  copy(state_->net->named_buffers(), other.state_->net->named_buffers());
}

const DetectorConfig& Detector::config() const { return state_->config; }

std::int64_t Detector::parameter_count() const {
  std::int64_t n = 0;
  for (const torch::Tensor& p : state_->net->parameters()) n += p.numel();
  return n;
}

std::vector<float> Detector::Weights() const {
  std::vector<float> values;
  values.reserve(static_cast<std::size_t>(parameter_count()));
  for (const torch::Tensor& p : state_->net->parameters()) {
    const torch::Tensor flat = p.detach().to(torch::kFloat32).contiguous().view(-1);
    values.insert(values.end(), flat.data_ptr<float>(), flat.data_ptr<float>() + flat.numel());
  }
  return values;
}

void Detector::Save(const std::string& path) const { net::SaveArchive(*this, path); }

Detector Detector::Load(const std::string& path, const AttachLayers& attach) {
  if (fs::is_directory(path)) throw MakeError(path, ": is a folder, expected a weights file (.pt)");
  if (!fs::is_regular_file(path)) throw MakeError(path, ": no such weights file");
  torch::serialize::InputArchive archive;
  net::ReadArchiveFile(path, "weights file", &archive);
  Detector detector(ParseDetectorConfig(net::ReadArchiveConfig(archive, path, "weights"),
                                        path + " (codiff_config)"));
  if (attach) attach(&detector);
  net::LoadNetwork(archive, &detector, path, "weights");
  net::CheckStateDigest(archive, detector, path, "weights");
  detector.state_->net->eval();
  return detector;
}

std::vector<Detection> Detector::DetectInLidarFrame(const lidar::PointCloud& cloud,
                                                    double sensor_height) const {
  std::vector<Detection> boxes = DetectInGroundFrame(MakeSample(cloud, sensor_height));
  GroundToLidar(sensor_height, &boxes);
  return boxes;
}

std::vector<Detection> Detector::DetectInGroundFrame(const DetectorSample& sample,
                                                     int max_pillars) const {
  torch::NoGradGuard no_grad;
  const std::optional<net::HeadOutput> out = net::Forward(*this, sample, max_pillars);
  if (!out) return {};
  return net::DecodeDetections(state_->config, *out);
}

namespace net {

PointPillarsNetImpl& Network(Detector& detector) { return *detector.state_->net; }

const PointPillarsNetImpl& Network(const Detector& detector) { return *detector.state_->net; }

namespace {

// The network of a const detector for a forward pass: torch runs modules only through non-const
// handles, and a forward pass changes neither weights nor config (network.h).
PointPillarsNetImpl& RunnableNetwork(const Detector& detector) {
  return const_cast<PointPillarsNetImpl&>(Network(detector));
}

}  // namespace

std::optional<HeadOutput> Forward(const Detector& detector, const DetectorSample& sample,
                                  int max_pillars) {
  const DetectorConfig& c = detector.config();
  GridConfig grid = c.grid;
  if (max_pillars > 0) grid.max_pillars = max_pillars;
  PillarBatch batch;
  Pillarizer(grid).Run(sample.x.data(), sample.y.data(), sample.z.data(), sample.intensity.data(),
                       sample.x.size(), &batch);
  if (batch.pillars == 0) return std::nullopt;
  return RunnableNetwork(detector).forward(
      ToTensors({&batch}, static_cast<std::int64_t>(c.grid.nx()) * c.grid.ny()));
}

std::optional<HeadOutput> ForwardFrozen(const Detector& detector, const DetectorSample& sample) {
  torch::NoGradGuard no_grad;
  PointPillarsNetImpl& network = RunnableNetwork(detector);
  const bool training = network.is_training();
  network.eval();
  std::optional<HeadOutput> out = Forward(detector, sample);
  network.train(training);
  return out;
}

torch::Tensor Neck(const Detector& detector, const std::vector<torch::Tensor>& scales) {
  return RunnableNetwork(detector).Neck(scales);
}

HeadOutput Heads(const Detector& detector, const torch::Tensor& features) {
  return RunnableNetwork(detector).Heads(features);
}

std::vector<Detection> DecodeDetections(const DetectorConfig& c, const HeadOutput& out) {
  // Peaks: cells that are the maximum of their 3 × 3 neighbourhood in their group's heatmap.
  const torch::Tensor heat = torch::sigmoid(out.heatmap);
  const torch::Tensor pooled = torch::max_pool2d(heat, 3, 1, 1);
  const torch::Tensor peaks = (heat * (heat == pooled)).reshape({-1});
  const std::int64_t top = std::min<std::int64_t>(peaks.size(0), c.postprocess.pre_nms_top);
  const auto [top_scores, top_index] = peaks.topk(top);
  const torch::Tensor box = out.box[0].reshape({kBoxCode, -1}).t().contiguous();  // [cells, 8]
  const torch::Tensor log_var = out.log_var[0].reshape({3, -1}).t().contiguous();
  const float* score = top_scores.data_ptr<float>();
  const std::int64_t* index = top_index.data_ptr<std::int64_t>();
  const std::int64_t nx = c.head_nx(), cells = nx * c.head_ny();

  std::vector<Box3d> decoded;
  std::vector<float> candidate_scores;
  std::vector<std::int64_t> candidate_cells;
  for (std::int64_t k = 0; k < top && score[k] >= c.postprocess.score_threshold; ++k) {
    const std::int64_t flat = index[k] % cells;  // drop the group
    decoded.push_back(DecodeBox(c, box.data_ptr<float>() + flat * kBoxCode,
                                static_cast<int>(flat % nx), static_cast<int>(flat / nx)));
    candidate_scores.push_back(score[k]);
    candidate_cells.push_back(flat);
  }
  std::vector<Detection> detections;
  for (const int i :
       RotatedNms(decoded, candidate_scores, c.postprocess.nms_iou, c.postprocess.max_detections)) {
    const float* v = log_var.data_ptr<float>() + candidate_cells[i] * 3;
    Detection d;
    d.box = decoded[i];
    d.score = candidate_scores[i];
    d.variance = {std::exp(v[0]), std::exp(v[1]), std::exp(v[2])};
    detections.push_back(d);
  }
  return detections;
}

}  // namespace net

}  // namespace codiff::pipeline
