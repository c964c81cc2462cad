// The detector end to end on synthetic sweeps: weights round trip and bad files, empty and
// garbage input, and a tiny model that learns a handful of frames.
#include "pipeline/detector/detector.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include "pipeline/detector/trainer.h"
#include "pipeline/evaluator.h"
#include "sim/error.h"
#include "sim/files.h"
#include "sim/random.h"

namespace codiff::pipeline {
namespace {

namespace fs = std::filesystem;

DetectorConfig TinyConfig() {
  DetectorConfig c;
  c.grid.x_min = c.grid.y_min = -12.8;
  c.grid.x_max = c.grid.y_max = 12.8;
  c.grid.max_pillars = 4096;
  c.network.pillar_channels = 16;
  c.network.layers = {1, 1, 1};
  c.network.channels = {16, 16, 32};
  c.network.upsample_channels = 16;
  return c;
}

// Ground points on a lattice and points on the sides and roofs of `cars` (z from the road).
DetectorSample SyntheticSample(std::uint64_t seed, int cars) {
  sim::Rng rng(seed);
  DetectorSample s;
  auto add = [&s](double x, double y, double z, double i) {
    s.x.push_back(static_cast<float>(x)), s.y.push_back(static_cast<float>(y));
    s.z.push_back(static_cast<float>(z)), s.intensity.push_back(static_cast<float>(i));
  };
  for (double x = -12.6; x < 12.8; x += 0.35) {
    for (double y = -12.6; y < 12.8; y += 0.35) add(x, y, 0.0, 0.1);
  }
  for (int c = 0; c < cars; ++c) {
    TrainingBox b;
    b.box.center = {-9 + 18 * rng.Uniform(), -9 + 18 * rng.Uniform(), 0.75};
    b.box.size = {4.2 + 0.4 * rng.Uniform(), 1.8, 1.5};
    b.box.yaw = (rng.Uniform() < 0.5 ? 0.0 : M_PI / 2) + 0.1 * (rng.Uniform() - 0.5);
    b.points = 300;
    const double cy = std::cos(b.box.yaw), sy = std::sin(b.box.yaw);
    for (int k = 0; k < b.points; ++k) {
      double u = rng.Uniform() - 0.5, v = rng.Uniform() - 0.5, w = rng.Uniform();
      const int face = static_cast<int>(rng.Uniform() * 3);  // side, end, roof
      if (face == 0) v = v < 0 ? -0.5 : 0.5;
      if (face == 1) u = u < 0 ? -0.5 : 0.5;
      if (face == 2) w = 1.0;
      const double lx = u * b.box.size.x(), ly = v * b.box.size.y();
      add(b.box.center.x() + cy * lx - sy * ly, b.box.center.y() + sy * lx + cy * ly,
          w * b.box.size.z(), 0.6);
    }
    s.boxes.push_back(b);
  }
  return s;
}

EvalFrame Score(const Detector& detector, const DetectorSample& sample, int index) {
  EvalFrame f;
  f.id = std::to_string(index);
  for (const Detection& d : detector.Detect(sample)) f.detections.push_back({d.box, d.score});
  for (const TrainingBox& b : sample.boxes) f.ground_truth.push_back({b.box, true});
  return f;
}

TEST(Detector, SaveLoadRoundTripGivesIdenticalOutputs) {
  Detector detector(TinyConfig(), 5);
  const fs::path path = fs::path(CODIFF_BINARY_DIR) / "test_out/detector_roundtrip.pt";
  detector.Save(path.string());
  const Detector loaded = Detector::Load(path.string());
  EXPECT_EQ(loaded.parameter_count(), detector.parameter_count());
  EXPECT_EQ(DetectorConfigToYaml(loaded.config()), DetectorConfigToYaml(detector.config()));
  DetectorConfig lenient = TinyConfig();
  lenient.postprocess.score_threshold = 0.0;  // an untrained head scores ~0.01 everywhere
  Detector a(lenient, 5);
  a.Save(path.string());
  const Detector b = Detector::Load(path.string());
  const DetectorSample sample = SyntheticSample(1, 3);
  const std::vector<Detection> da = a.Detect(sample), db = b.Detect(sample);
  ASSERT_EQ(da.size(), db.size());
  ASSERT_FALSE(da.empty());
  for (std::size_t i = 0; i < da.size(); ++i) {
    EXPECT_EQ(da[i].score, db[i].score);
    EXPECT_EQ(da[i].box.center, db[i].box.center);
  }
}

TEST(Detector, BadWeightFilesGiveErrorsNamingTheFile) {
  const fs::path dir = fs::path(CODIFF_BINARY_DIR) / "test_out";
  fs::create_directories(dir);
  const std::string missing = (dir / "no_such.pt").string();
  EXPECT_THROW(
      {
        try {
          Detector::Load(missing);
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("no_such.pt"), std::string::npos);
          throw;
        }
      },
      Error);
  const std::string corrupt = (dir / "corrupt.pt").string();
  std::ofstream(corrupt) << "not a zip archive";
  EXPECT_THROW(Detector::Load(corrupt), Error);
  // A truncated real file.
  const std::string good = (dir / "good.pt").string();
  Detector(TinyConfig()).Save(good);
  const std::string truncated = (dir / "truncated.pt").string();
  fs::copy_file(good, truncated, fs::copy_options::overwrite_existing);
  fs::resize_file(truncated, fs::file_size(good) / 2);
  EXPECT_THROW(Detector::Load(truncated), Error);
  // A folder where a file was expected says so.
  try {
    Detector::Load(dir.string());
    ADD_FAILURE() << "a folder loaded as weights";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), dir.string() + ": is a folder, expected a weights file (.pt)");
  }
}

TEST(Detector, DamagedTensorBytesAreDetected) {
  // libtorch's zip reader checks no CRC: bytes flipped inside the tensor data used to load
  // silently and give a worse detector. The digest stored beside the tensors catches them.
  const fs::path dir = fs::path(CODIFF_BINARY_DIR) / "test_out";
  fs::create_directories(dir);
  const std::string good = (dir / "digest_good.pt").string();
  Detector(TinyConfig()).Save(good);
  EXPECT_NO_THROW(Detector::Load(good));
  std::string bytes = sim::ReadFileOrThrow(good);
  for (std::size_t i = bytes.size() / 2; i < bytes.size() / 2 + 64; ++i) bytes[i] ^= 0x5a;
  const std::string damaged = (dir / "digest_damaged.pt").string();
  std::ofstream(damaged, std::ios::binary) << bytes;
  try {
    Detector::Load(damaged);
    ADD_FAILURE() << "damaged weights loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(damaged + ": weights file is damaged"), std::string::npos)
        << e.what();
  }
}

TEST(Detector, ConfigWithoutBlocksIsAnErrorNamingTheField) {
  DetectorConfig c = TinyConfig();
  c.network.layers.clear();
  c.network.channels.clear();
  try {
    c.Validate("tiny.yaml");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tiny.yaml: detector field 'network.layers'"),
              std::string::npos)
        << e.what();
  }
}

TEST(Detector, EmptyAndGarbageInputGiveDefinedOutput) {
  DetectorConfig c = TinyConfig();
  c.postprocess.score_threshold = 0.0;
  const Detector detector(c);
  EXPECT_TRUE(detector.Detect(DetectorSample{}).empty());
  DetectorSample garbage;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (float v : {nan, 1e9f, -1e9f, std::numeric_limits<float>::infinity()}) {
    garbage.x.push_back(v), garbage.y.push_back(0.f), garbage.z.push_back(1.f);
    garbage.intensity.push_back(0.5f);
  }
  EXPECT_TRUE(detector.Detect(garbage).empty());  // nothing lands in the grid
}

TEST(Detector, TinyModelLearnsAHandfulOfFrames) {
  Detector detector(TinyConfig(), 11);
  TrainConfig train;
  train.steps = 160;
  train.batch_size = 2;
  train.warmup_steps = 10;
  train.learning_rate = 3e-3;
  std::vector<DetectorSample> frames;
  for (int i = 0; i < 4; ++i) frames.push_back(SyntheticSample(100 + i, 4));

  std::vector<EvalFrame> before;
  for (int i = 0; i < 4; ++i) before.push_back(Score(detector, frames[i], i));
  DetectorTrainer trainer(&detector, train);
  const LossConfig train_weights = detector.config().loss;
  double first = 0, last = 0;
  for (int step = 0; step < train.steps; ++step) {
    const StepLosses l = trainer.Step({frames[(2 * step) % 4], frames[(2 * step + 1) % 4]},
                                      /*augment=*/false);
    ASSERT_TRUE(std::isfinite(l.total));
    // The uncertainty term goes negative as the variances shrink: watch what must fall.
    const double fit = l.cls + train_weights.regression_weight * l.box;
    if (step < 10) first += fit / 10;
    if (step >= train.steps - 10) last += fit / 10;
  }
  EXPECT_LT(last, 0.5 * first);
  std::vector<EvalFrame> after;
  for (int i = 0; i < 4; ++i) after.push_back(Score(detector, frames[i], i));
  const double ap_before = Evaluate(before).Ap(0.5), ap_after = Evaluate(after).Ap(0.5);
  EXPECT_LT(ap_before, 0.1);
  EXPECT_GT(ap_after, 0.8) << "loss " << first << " -> " << last;
}

TEST(Detector, CheckpointResumesTheSameTrajectory) {
  const fs::path path = fs::path(CODIFF_BINARY_DIR) / "test_out/detector_checkpoint.pt";
  TrainConfig train;
  train.steps = 6;
  train.batch_size = 1;
  const std::vector<DetectorSample> frames{SyntheticSample(7, 3), SyntheticSample(8, 3)};
  auto run = [&](int from, int to, Detector* d, DetectorTrainer* t) {
    double loss = 0;
    for (int s = from; s < to; ++s) loss = t->Step({frames[s % 2]}).total;
    (void)d;
    return loss;
  };
  Detector straight(TinyConfig(), 3);
  DetectorTrainer straight_trainer(&straight, train);
  const double straight_loss = run(0, 6, &straight, &straight_trainer);

  Detector first(TinyConfig(), 3);
  DetectorTrainer first_trainer(&first, train);
  run(0, 3, &first, &first_trainer);
  first_trainer.SaveCheckpoint(path.string());
  Detector resumed(TinyConfig(), 99);  // different init: everything must come from the file
  DetectorTrainer resumed_trainer(&resumed, train);
  resumed_trainer.LoadCheckpoint(path.string());
  EXPECT_EQ(resumed_trainer.step(), 3);
  EXPECT_NEAR(run(3, 6, &resumed, &resumed_trainer), straight_loss, 1e-4 * std::abs(straight_loss));
}

}  // namespace
}  // namespace codiff::pipeline
