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
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/random.h"
#include "tests/detector/damaged_weights.h"
#include "tests/detector/synthetic_sample.h"
#include "tests/detector/tiny_detector.h"

namespace codiff::pipeline {
namespace {

namespace fs = std::filesystem;

DetectorConfig TinyConfig() { return TinyDetectorConfig(16); }

EvalFrame Score(const Detector& detector, const DetectorSample& sample, int index) {
  EvalFrame f;
  f.id = std::to_string(index);
  for (const Detection& d : detector.DetectInGroundFrame(sample))
    f.detections.push_back({d.box, d.score});
  for (const TrainingBox& b : sample.boxes)
    f.ground_truth.push_back({b.box, true, sim::ActorClassName(b.cls)});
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
  const std::vector<Detection> da = a.DetectInGroundFrame(sample),
                               db = b.DetectInGroundFrame(sample);
  ASSERT_EQ(da.size(), db.size());
  ASSERT_FALSE(da.empty());
  for (std::size_t i = 0; i < da.size(); ++i) {
    EXPECT_EQ(da[i].score, db[i].score);
    EXPECT_EQ(da[i].box.center, db[i].box.center);
  }
}

TEST(Detector, CopiedWeightsGiveTheSameOutputsAtAnotherPillarBudget) {
  DetectorConfig lenient = TinyConfig();
  lenient.postprocess.score_threshold = 0.0;
  const Detector source(lenient, 5);
  DetectorConfig smaller = lenient;
  smaller.grid.max_pillars = lenient.grid.max_pillars / 2;
  Detector target(smaller, 9);
  const DetectorSample sample = SyntheticSample(2, 3);
  // Compared at one budget: the sample fills more pillars than the smaller one.
  const int budget = lenient.grid.max_pillars;
  const std::vector<Detection> before = target.DetectInGroundFrame(sample, budget);
  target.CopyWeightsFrom(source, "source.pt");
  const std::vector<Detection> from = source.DetectInGroundFrame(sample),
                               to = target.DetectInGroundFrame(sample, budget);
  ASSERT_FALSE(from.empty());
  ASSERT_EQ(from.size(), to.size());
  bool changed = before.size() != to.size();
  for (std::size_t i = 0; i < from.size(); ++i) {
    EXPECT_EQ(from[i].score, to[i].score);
    EXPECT_EQ(from[i].box.center, to[i].box.center);
    changed = changed || before[i].score != to[i].score;
  }
  EXPECT_TRUE(changed) << "the two seeds gave the same network";
  EXPECT_EQ(target.config().grid.max_pillars, smaller.grid.max_pillars);

  DetectorConfig wider = lenient;
  wider.network.channels = {16, 16, 64};
  Detector other(wider, 9);
  try {
    other.CopyWeightsFrom(source, "source.pt");
    FAIL() << "copied weights into another network";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("source.pt: its 'network' settings differ"),
              std::string::npos)
        << e.what();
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
  // Regression: a damaged TorchScript source escaped as an internal error naming no file.
  const std::string damaged = (dir / "damaged_source.pt").string();
  testing_weights::WriteWithDamagedTorchScript(good, damaged);
  EXPECT_EQ(testing_weights::ErrorOf([&] { Detector::Load(damaged); }),
            damaged + ": not a readable weights file (corrupt or truncated)");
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
  std::string bytes = ReadFileOrThrow(good);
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

TEST(Detector, WeightsOfAnotherArchitectureNameTheFileAndBothArchitectures) {
  // A weights file whose tag says another head: the tag is stored uncompressed in the archive,
  // so rewriting it in place (same length) makes a file of a different architecture.
  const fs::path dir = fs::path(CODIFF_BINARY_DIR) / "test_out";
  fs::create_directories(dir);
  const std::string good = (dir / "arch_good.pt").string();
  Detector(TinyConfig()).Save(good);
  std::string bytes = ReadFileOrThrow(good);
  const std::string tag = "codiff-pointpillars-center-v2", other = "codiff-pointpillars-anchor-v1";
  ASSERT_EQ(tag.size(), other.size());
  const std::size_t at = bytes.find(tag);
  ASSERT_NE(at, std::string::npos);
  bytes.replace(at, tag.size(), other);
  const std::string old = (dir / "arch_old.pt").string();
  std::ofstream(old, std::ios::binary) << bytes;
  try {
    Detector::Load(old);
    FAIL() << "weights of another architecture loaded";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), old + ": weights of architecture '" + other +
                                         "', this codiff reads '" + tag +
                                         "' (retrain with codiff train detector)");
  }
}

TEST(Detector, AScenarioSpawningAClassTheHeadDoesNotKnowIsAnError) {
  DetectorConfig c = TinyConfig();
  c.head.groups = {"car+van", "truck+bus", "motorcycle"};
  sim::Scenario scenario;
  scenario.source_file = "bikes.yaml";
  EXPECT_NO_THROW(RequireKnownClasses(c, scenario, "w.pt"));  // bicycle share 0 by default
  scenario.demand.mix.bicycle = 0.1;
  try {
    RequireKnownClasses(c, scenario, "w.pt");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()),
              "bikes.yaml: demand.mix spawns class 'bicycle', which no class group of the "
              "detector in w.pt knows (head.groups); retrain with it or set its share to 0");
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
  EXPECT_TRUE(detector.DetectInGroundFrame(DetectorSample{}).empty());
  DetectorSample garbage;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (float v : {nan, 1e9f, -1e9f, std::numeric_limits<float>::infinity()}) {
    garbage.x.push_back(v), garbage.y.push_back(0.f), garbage.z.push_back(1.f);
    garbage.intensity.push_back(0.5f);
  }
  EXPECT_TRUE(detector.DetectInGroundFrame(garbage).empty());  // nothing lands in the grid
}

// Whether (x, y, z) lies inside `b` (grown by `margin` m on every side).
bool Inside(const Box3d& b, double x, double y, double z, double margin) {
  const double c = std::cos(b.yaw), s = std::sin(b.yaw);
  const double dx = x - b.center.x(), dy = y - b.center.y();
  const double u = c * dx + s * dy, v = -s * dx + c * dy;
  return std::abs(u) <= 0.5 * b.size.x() + margin && std::abs(v) <= 0.5 * b.size.y() + margin &&
         std::abs(z - b.center.z()) <= 0.5 * b.size.z() + margin;
}

TEST(Detector, PlanarPointsMoveByTheMapAndTheTranslation) {
  // A quarter turn and a shift: (1, 0) → (0, 1) + t, (0, 2) → (−2, 0) + t; exact in float.
  std::vector<float> x{1.f, 0.f}, y{0.f, 2.f};
  Eigen::Matrix2f A;
  A << 0.f, -1.f, 1.f, 0.f;
  MapPlanarPoints(A, Eigen::Vector2f(3.f, -4.f), &x, &y);
  EXPECT_EQ(x, (std::vector<float>{3.f, 1.f}));
  EXPECT_EQ(y, (std::vector<float>{-3.f, -4.f}));
  // A mirror about x with no shift flips y only.
  A << 1.f, 0.f, 0.f, -1.f;
  MapPlanarPoints(A, Eigen::Vector2f::Zero(), &x, &y);
  EXPECT_EQ(x, (std::vector<float>{3.f, 1.f}));
  EXPECT_EQ(y, (std::vector<float>{3.f, 4.f}));
  std::vector<float> short_y{0.f};
  EXPECT_THROW(MapPlanarPoints(A, Eigen::Vector2f::Zero(), &x, &short_y), codiff::Error);
}

TEST(Detector, AugmentationKeepsEveryPointInsideItsRotatedBox) {
  const DetectorSample original = SyntheticSample(42, 3);
  // The synthetic points of box k are the 300 points after the ground lattice, in box order.
  const std::size_t ground = original.x.size() - 3 * 300;
  TrainConfig train;  // flip, ±180°, 0.95–1.05 scale
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    DetectorSample s = original;
    Augment(train, seed, &s);
    ASSERT_EQ(s.x.size(), original.x.size());
    for (std::size_t k = 0; k < s.boxes.size(); ++k) {
      for (std::size_t i = ground + 300 * k; i < ground + 300 * (k + 1); ++i) {
        ASSERT_TRUE(Inside(s.boxes[k].box, s.x[i], s.y[i], s.z[i], 1e-4))
            << "seed " << seed << " box " << k << " point " << i;
      }
      // The heading stays in (-π, π] and the size is scaled with the points.
      EXPECT_GT(s.boxes[k].box.yaw, -M_PI);
      EXPECT_LE(s.boxes[k].box.yaw, M_PI);
      const double scale = s.boxes[k].box.size.x() / original.boxes[k].box.size.x();
      EXPECT_GE(scale, 0.95 - 1e-9);
      EXPECT_LE(scale, 1.05 + 1e-9);
    }
  }
}

TEST(Detector, AugmentationKeepsEverySendersPointWhereTheEgoSeesIt) {
  // The ego's points are a sender's points placed in the ego's G with the sender's pose: after
  // any augmentation the augmented sender points, placed with the augmented pose, are the
  // augmented ego points.
  Rng rng(5);
  DetectorSample s;
  DetectorSample::Sender sender;
  sender.x_m = 7.0, sender.y_m = -3.0, sender.yaw = 2.5;
  const double c = std::cos(sender.yaw), sn = std::sin(sender.yaw);
  for (int i = 0; i < 50; ++i) {
    const double x = 20 * rng.Uniform() - 10, y = 20 * rng.Uniform() - 10, z = rng.Uniform();
    sender.x.push_back(static_cast<float>(x)), sender.y.push_back(static_cast<float>(y));
    sender.z.push_back(static_cast<float>(z)), sender.intensity.push_back(0.5f);
    s.x.push_back(static_cast<float>(c * x - sn * y + sender.x_m));
    s.y.push_back(static_cast<float>(sn * x + c * y + sender.y_m));
    s.z.push_back(static_cast<float>(z)), s.intensity.push_back(0.5f);
  }
  s.senders.push_back(sender);
  TrainConfig train;  // flip, ±180°, 0.95–1.05 scale
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    DetectorSample a = s;
    Augment(train, seed, &a);
    const DetectorSample::Sender& t = a.senders[0];
    EXPECT_GT(t.yaw, -M_PI);
    EXPECT_LE(t.yaw, M_PI);
    const double ct = std::cos(t.yaw), st = std::sin(t.yaw);
    for (std::size_t i = 0; i < a.x.size(); ++i) {
      // float32 coordinates of ~10 m: 1e-5 relative.
      EXPECT_NEAR(ct * t.x[i] - st * t.y[i] + t.x_m, a.x[i], 1e-4) << "seed " << seed;
      EXPECT_NEAR(st * t.x[i] + ct * t.y[i] + t.y_m, a.y[i], 1e-4) << "seed " << seed;
      EXPECT_NEAR(t.z[i], a.z[i], 1e-5);
    }
  }
  // A sender given in the ego's own frame (the identity pose) stays in it.
  DetectorSample in_ego = s;
  in_ego.senders[0].x = s.x, in_ego.senders[0].y = s.y, in_ego.senders[0].z = s.z;
  in_ego.senders[0].x_m = in_ego.senders[0].y_m = in_ego.senders[0].yaw = 0.0;
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    DetectorSample a = in_ego;
    Augment(train, seed, &a);
    const DetectorSample::Sender& t = a.senders[0];
    EXPECT_NEAR(t.x_m, 0.0, 1e-12);
    EXPECT_NEAR(t.y_m, 0.0, 1e-12);
    EXPECT_NEAR(t.yaw, 0.0, 1e-12);
    for (std::size_t i = 0; i < a.x.size(); ++i) {
      EXPECT_EQ(t.x[i], a.x[i]);
      EXPECT_EQ(t.y[i], a.y[i]);
    }
  }
}

TEST(Detector, TinyModelLearnsAHandfulOfFrames) {
  // Two layers per block: a 12 m bus must fit the receptive field of its centre cell.
  DetectorConfig config = TinyConfig();
  config.network.layers = {2, 2, 2};
  Detector detector(config, 11);
  TrainConfig train;
  train.steps = 480;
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
    const double fit = l.heatmap + train_weights.regression_weight * l.box;
    if (step < 10) first += fit / 10;
    if (step >= train.steps - 10) last += fit / 10;
  }
  EXPECT_LT(last, 0.5 * first);
  std::vector<EvalFrame> after;
  for (int i = 0; i < 4; ++i) after.push_back(Score(detector, frames[i], i));
  const double ap_before = Evaluate(before).Ap(0.5).value();
  const double ap_after = Evaluate(after).Ap(0.5).value();
  EXPECT_LT(ap_before, 0.1);
  EXPECT_GT(ap_after, 0.8) << "loss " << first << " -> " << last;
  // Headings at any angle, over the full circle: every matched box within 30° — no flip (180°)
  // and no sideways box (90°); a car box turned by ~30° about its centre is at IoU 0.5 itself, so
  // a tighter bound would test the optimiser's luck (on one CPU 320 steps reach 0.54 AP and a
  // 19° car, on another > 0.8 and < 10°), not whether the heading is learnt.
  for (int i = 0; i < 4; ++i) {
    for (const Detection& d : detector.DetectInGroundFrame(frames[i])) {
      for (const TrainingBox& g : frames[i].boxes) {
        if (BevIou(d.box, g.box) < 0.5) continue;
        EXPECT_LT(std::abs(std::remainder(d.box.yaw - g.box.yaw, 2 * M_PI)), 30 * M_PI / 180)
            << sim::ActorClassName(g.cls) << " at " << g.box.yaw;
      }
    }
  }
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

// The weights' moving average follows its recurrence over the live weights step by step, with
// the ramp min(decay, (1 + k) / (10 + k)); swapped in, the detector holds it, swapped back the
// live weights; and a checkpoint carries it to a resumed trainer.
TEST(Detector, MovingAverageFollowsItsRecurrenceAndResumes) {
  const std::string path =
      (fs::path(CODIFF_BINARY_DIR) / "test_out/detector_average_checkpoint.pt").string();
  TrainConfig train;
  train.steps = 6;
  train.batch_size = 1;
  train.ema_decay = 0.2;  // below the ramp from the third step on: both branches are used
  const std::vector<DetectorSample> frames{SyntheticSample(7, 3), SyntheticSample(8, 3)};
  // Float32 sums of the same terms in the same order: equal up to rounding.
  auto same = [](const std::vector<float>& a, const std::vector<float>& b) {
    if (a.size() != b.size()) return false;
    for (std::size_t i = 0; i < a.size(); ++i) {
      if (std::abs(a[i] - b[i]) > 1e-6f + 1e-5f * std::abs(b[i])) return false;
    }
    return true;
  };
  Detector detector(TinyConfig(), 3);
  DetectorTrainer trainer(&detector, train);
  std::vector<float> expected = detector.Weights();
  for (int k = 0; k < 4; ++k) {
    trainer.Step({frames[k % 2]});
    const auto decay = static_cast<float>(std::min(0.2, (1.0 + k) / (10.0 + k)));
    const std::vector<float> now = detector.Weights();
    for (std::size_t i = 0; i < now.size(); ++i) {
      expected[i] = decay * expected[i] + (1 - decay) * now[i];
    }
  }
  const std::vector<float> live = detector.Weights();
  ASSERT_FALSE(same(live, expected));  // four steps moved the weights away from their average
  trainer.SwapAveragedWeights();
  EXPECT_TRUE(same(detector.Weights(), expected));
  trainer.SwapAveragedWeights();
  EXPECT_TRUE(same(detector.Weights(), live));

  trainer.SaveCheckpoint(path);
  Detector resumed(TinyConfig(), 99);
  DetectorTrainer resumed_trainer(&resumed, train);
  resumed_trainer.LoadCheckpoint(path);
  EXPECT_TRUE(same(resumed.Weights(), live));
  resumed_trainer.SwapAveragedWeights();
  EXPECT_TRUE(same(resumed.Weights(), expected));
}

// A checkpoint records what drew its samples; another stream, or a checkpoint that recorded none
// (written before checkpoints did), is refused with both values named.
TEST(Detector, CheckpointRefusesAnotherStream) {
  const std::string path =
      (fs::path(CODIFF_BINARY_DIR) / "test_out/detector_stream_checkpoint.pt").string();
  TrainConfig train;
  Detector detector(TinyConfig(), 3);
  DetectorTrainer trainer(&detector, train);
  const StreamRecord stream{{"--scenario", "a.yaml (fnv1a64 01)"}, {"--first-seed", "1000"}};
  trainer.SaveCheckpoint(path, stream);
  trainer.LoadCheckpoint(path, stream);
  StreamRecord other = stream;
  other[0].second = "b.yaml (fnv1a64 02)";
  other.emplace_back("--senders", "4");
  try {
    trainer.LoadCheckpoint(path, other);
    ADD_FAILURE() << "another stream was resumed";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()),
              path +
                  ": trained on another stream than this run's (checkpoint --scenario a.yaml "
                  "(fnv1a64 01), this run --scenario b.yaml (fnv1a64 02); checkpoint --senders "
                  "(not given), this run --senders 4): resume with the checkpoint's settings, or "
                  "drop --resume to start afresh");
  }
  trainer.SaveCheckpoint(path);  // no stream: as one written before checkpoints recorded theirs
  try {
    trainer.LoadCheckpoint(path, stream);
    ADD_FAILURE() << "a checkpoint without a stream was resumed under one";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("records no training stream"), std::string::npos)
        << e.what();
  }
  trainer.LoadCheckpoint(path);  // what the library's own callers resume: nothing to check
}

// Regression: a checkpoint whose TorchScript source is damaged escaped as an internal error.
TEST(Detector, ADamagedCheckpointIsAnErrorNamingTheFile) {
  const fs::path dir = fs::path(CODIFF_BINARY_DIR) / "test_out";
  fs::create_directories(dir);
  const std::string good = (dir / "checkpoint_good.pt").string();
  const std::string damaged = (dir / "checkpoint_damaged.pt").string();
  TrainConfig train;
  train.batch_size = 1;
  Detector detector(TinyConfig(), 3);
  DetectorTrainer trainer(&detector, train);
  trainer.SaveCheckpoint(good);
  testing_weights::WriteWithDamagedTorchScript(good, damaged);
  EXPECT_EQ(testing_weights::ErrorOf([&] { trainer.LoadCheckpoint(damaged); }),
            damaged + ": not a readable checkpoint (corrupt or truncated)");
}

}  // namespace
}  // namespace codiff::pipeline
