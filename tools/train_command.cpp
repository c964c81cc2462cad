// codiff train detector [--scenario FILE ...] [--data DIR ...] [--cache DIR ...] --out DIR
//                       [--config FILE]
//                       [--train-config FILE] [--steps N] [--first-seed S] [--resume]
//                       [--ahead N] [--rare-weight W] [--fused [--fusion-range M]]
//                       [--init WEIGHTS] [--learning-rate LR] [--rotate-networks]
//                       [--ema-decay D] [--validate DIR [--validate-every N]
//                       [--patience K [--min-gain G]]]
// codiff train fusion --method fcooper|attfuse|coalign|v2vnet|v2xvit [the same options]
//                     [--senders N] [--sigma-min M] [--sigma-max M] [--delay-max MS]
// codiff train tcm --stage ae|diffusion|finetune [the fusion options] [--compression-rate N]
//                  [--condition none|add|concat] [--target fused|truth] [--start-step T]
//                  [--noised-from target|base] [--detection-weight W]
// Trains the PointPillars detector on frames simulated on the fly (fresh seeds per episode, no
// disk, on a thread ahead of the learner), read from OPV2V-format folders, or read from frame
// caches (codiff cache build: the same episodes, simulated once, shuffled frame by frame); writes
// DIR/detector.pt, DIR/checkpoint.pt, DIR/log.csv and the effective configs beside them.
// `train fusion` fine-tunes the detector (default: the shipped weights) for a feature-fusion
// method: each sample is an agent's sweep with its nearest senders' at noisy poses (and, with
// --delay-max, of a tick up to that much earlier), their maps fused before the heads
// (pipeline/fusion/training.h). `train tcm` trains CoDiff's Time Calibration Module one stage at
// a time (pipeline/tcm/tcm_trainer.h) over AttFuse's weights (default: the shipped ones): stage
// ae makes weights trained for "codiff" with fresh TCM layers (or, from a TCM's weights, trains
// its codec anew for another --compression-rate), diffusion and finetune continue from the
// previous stage's (--init).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/cache/frame_cache.h"
#include "pipeline/cooperative/fusion.h"
#include "pipeline/cooperative/fusion_validation.h"
#include "pipeline/cooperative/methods.h"
#include "pipeline/detector/detector.h"
#include "pipeline/detector/trainer.h"
#include "pipeline/detector/training_stream.h"
#include "pipeline/detector/validation.h"
#include "pipeline/frame_source.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/fusion/training.h"
#include "pipeline/line_plot.h"
#include "pipeline/tcm/latent_level.h"
#include "pipeline/tcm/latent_trainer.h"
#include "pipeline/tcm/tcm_trainer.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/progress.h"
#include "sim/base/random.h"
#include "tools/commands.h"
#include "tools/flags.h"

namespace codiff::tools {

namespace {

namespace fs = std::filesystem;

struct TrainFlags {
  std::vector<std::string> scenarios;
  std::vector<std::string> data;
  std::vector<std::string> caches;  ///< --cache: frame caches (codiff cache build)
  std::string validate;             ///< --validate: a frame cache of held-out seeds
  int validate_every = 1000;
  int patience = 0;  ///< stop after this many validations without a gain (0: never)
  double min_gain = 0.005;
  std::string out;
  std::string config;
  std::string train_config;
  int steps = -1;
  std::int64_t first_seed = 1000;
  int episode_frames = 300;
  int scan_every = 5;
  int pool = 48;
  int checkpoint_every = 250;
  double minutes = 0;  ///< --minutes: stop with a checkpoint after this long (0: never)
  int threads = 2;
  int ahead = 0;
  bool fused = false;
  double fusion_range = 70.0;
  double rare_weight = 3.0;
  bool resume = false;
  std::string init;
  double learning_rate = 0.0;
  double ema_decay = -1;  ///< --ema-decay (unset: the training config's)
  bool rotate_networks = false;
  std::string method;           ///< train fusion: the feature-fusion method
  int heads_first = 300;        ///< train fusion: steps in which only the heads learn
  bool frozen_senders = false;  ///< train fusion: senders encoded as at run time, no gradients
  pipeline::CooperativeSampling sampling;
  std::string tcm_stage;  ///< train tcm: ae | diffusion | finetune
  /// train tcm: settings of the TCM (unset: the init's, or the defaults at stage ae).
  int compression_rate = 0, start_step = -1;
  std::string condition, target, noised_from, decode, base, process;
  double detection_weight = -1;
  int width = 0, sampling_steps = 0;
  std::string attention;  ///< --attention on | off (unset: the init's)
  double min_snr_gamma = -1, bridge_noise = -1;
  std::string x0_loss;
  /// train tcm --stage diffusion on a latent level (codiff cache latents) instead of samples.
  std::string latents, validate_latents;
  int crop = 64;
  double oversample = 0.5;
};

template <typename T>
T LoadConfigFile(const std::string& path) {
  return path.empty() ? T{} : config::ReadConfigText<T>(ReadFileOrThrow(path), path);
}

// The --cache folders, each opened once: the stream, its record and the held-out check read the
// same manifests.
using Caches = std::vector<std::shared_ptr<const pipeline::FrameCache>>;

Caches OpenCaches(const std::vector<std::string>& dirs) {
  Caches caches;
  for (const std::string& dir : dirs) caches.push_back(pipeline::FrameCache::Open(dir));
  return caches;
}

// Episodes from frame caches: one frame each, shuffled across the caches' episodes.
std::function<std::unique_ptr<pipeline::FrameSource>(std::int64_t)> CachedEpisodes(
    const TrainFlags& flags, const Caches& caches, const pipeline::DetectorConfig& config,
    std::uint64_t seed) {
  const int history = flags.sampling.max_delay_frames;
  for (const auto& cache : caches) {
    const std::string& dir = cache->dir();
    for (const std::string& name : cache->classes()) {
      sim::ActorClass cls = sim::ActorClass::kCar;
      if (!sim::ParseActorClass(name, &cls) || config.head.GroupOf(cls) < 0) {
        throw MakeError(dir, ": its frames hold actors of class '", name,
                        "', which no class group of the detector knows (head.groups)");
      }
    }
    if (cache->history_ticks() < history) {
      throw MakeError(dir, ": ", cache->history_ticks(), " history ticks per frame (--history ",
                      cache->history_ticks(), "); --delay-max ", 100 * history, " needs ", history,
                      ": build a cache with --history ", history);
    }
  }
  return pipeline::ShuffledClips(caches, seed + 29, history);
}

std::function<std::unique_ptr<pipeline::FrameSource>(std::int64_t)> EpisodeMaker(
    const TrainFlags& flags, const Caches& caches, const pipeline::DetectorConfig& config,
    std::uint64_t seed) {
  if (!caches.empty()) return CachedEpisodes(flags, caches, config, seed);
  std::vector<sim::Scenario> scenarios;
  for (const std::string& file : flags.scenarios) {
    sim::Scenario s = sim::LoadScenario(file);
    pipeline::RequireKnownClasses(config, s,
                                  flags.config.empty() ? "the default config" : flags.config);
    s.frames = flags.episode_frames;
    sim::Validate(s);
    scenarios.push_back(std::move(s));
  }
  const std::vector<std::string> dirs = flags.data;
  const std::int64_t first_seed = flags.first_seed;
  const int scan_every = flags.scan_every;
  // The ticks a delayed sender's message comes from are scanned too.
  const int history = flags.sampling.max_delay_frames;
  const bool rotate = flags.rotate_networks;
  return [scenarios, dirs, first_seed, scan_every, history,
          rotate](std::int64_t episode) -> std::unique_ptr<pipeline::FrameSource> {
    if (!scenarios.empty()) {
      // Episode i: scenario i mod n with its own seed, never one of the evaluation seeds.
      const pipeline::TrainingEpisode ep =
          pipeline::TrainingEpisodeOf(scenarios, first_seed, rotate, episode);
      return std::make_unique<pipeline::SimulatedFrames>(ep.scenario, ep.seed, scan_every, history);
    }
    return std::make_unique<pipeline::DatasetFrames>(dirs[episode % dirs.size()]);
  };
}

// The checks on the flags that come before anything is read.
void CheckSources(const TrainFlags& flags) {
  if (!flags.latents.empty()) {
    if (flags.tcm_stage != "diffusion" || !flags.scenarios.empty() || !flags.data.empty() ||
        !flags.caches.empty()) {
      throw MakeError(
          "--latents: trains stage diffusion alone, from the level (no --scenario, "
          "--data or --cache)");
    }
    return;
  }
  if (!flags.validate_latents.empty()) {
    throw MakeError("--validate-latents: needs --latents DIR (training on a latent level)");
  }
  const int sources = !flags.scenarios.empty() + !flags.data.empty() + !flags.caches.empty();
  if (sources != 1) {
    throw MakeError("train ", flags.method.empty() ? "detector" : "fusion",
                    ": give one of --scenario FILE..., --data DIR... or --cache DIR...");
  }
  if (!flags.validate.empty() && (flags.fused || !flags.tcm_stage.empty())) {
    throw MakeError("--validate: train detector (without --fused) and train fusion validate; ",
                    flags.fused ? "early fusion" : "the TCM", " does not yet");
  }
  if (flags.patience > 0 && flags.validate.empty()) {
    throw MakeError("--patience: needs --validate DIR (the held-out frames it watches)");
  }
  if (!(flags.rare_weight >= 1.0)) {
    throw MakeError("--rare-weight: expected a number >= 1, got ", flags.rare_weight);
  }
}

// What a run trains: the detector alone, a fusion method's, or one stage of the TCM.
struct TrainKind {
  bool tcm = false;     ///< train tcm
  bool fusion = false;  ///< train fusion or train tcm
  pipeline::tcm::TcmStage stage = pipeline::tcm::TcmStage::kAutoencoder;  ///< train tcm's
};

TrainKind KindOf(const TrainFlags& flags) {
  TrainKind kind;
  kind.tcm = !flags.tcm_stage.empty();
  kind.fusion = !flags.method.empty() || kind.tcm;
  if (kind.tcm) kind.stage = pipeline::tcm::ParseTcmStage(flags.tcm_stage, "--stage");
  return kind;
}

// The weights a run starts from ("": none). A fusion fine-tune starts from a detector and keeps
// its architecture; the TCM's first stage from AttFuse's weights (its base fusion), the others
// from the stage before.
std::string InitWeights(const TrainFlags& flags, const TrainKind& kind) {
  std::string init = kind.fusion ? WeightsOrShipped(flags.init) : flags.init;
  if (kind.tcm && flags.init.empty()) {
    init = kind.stage == pipeline::tcm::TcmStage::kAutoencoder
               ? FindShippedWeights("fusion_attfuse.pt")
               : "";
    if (init.empty()) {
      throw MakeError("train tcm --stage ", flags.tcm_stage,
                      ": give --init WEIGHTS (the previous stage's detector.pt)");
    }
  }
  return init;
}

// The TCM's settings of `config`, the weights `init`'s: stage ae starts a TCM over AttFuse's
// weights, or re-trains the codec of a TCM for another compression rate (an ablation variant:
// its layers of the same shape are kept, the denoiser's inner ones among them); the other
// stages continue the stage before. The flags given override them.
void SetTcmConfig(const TrainFlags& flags, const TrainKind& kind, const std::string& init,
                  pipeline::DetectorConfig* config) {
  const bool first = kind.stage == pipeline::tcm::TcmStage::kAutoencoder;
  const bool fresh = first && config->trained_for == pipeline::tcm::kBaseTrainedFor;
  if (first && !fresh && config->trained_for != pipeline::tcm::kTrainedFor) {
    throw MakeError(init, ": weights trained for '", config->trained_for,
                    "'; stage ae starts from AttFuse's (the TCM's base fusion, trained for "
                    "attfuse) or from a TCM's (trained for codiff, another compression rate)");
  }
  if (!first && config->trained_for != pipeline::tcm::kTrainedFor) {
    throw MakeError(init, ": weights trained for '", config->trained_for, "'; stage ",
                    flags.tcm_stage,
                    " continues weights trained for codiff (the previous stage's)");
  }
  if (fresh) config->tcm = pipeline::tcm::TcmConfig{};
  config->trained_for = pipeline::tcm::kTrainedFor;
  pipeline::tcm::TcmConfig& t = config->tcm;
  if (flags.compression_rate > 0) t.compression_rate = flags.compression_rate;
  if (!flags.condition.empty()) t.condition = flags.condition;
  if (!flags.target.empty()) t.target = flags.target;
  if (!flags.noised_from.empty()) t.noised_from = flags.noised_from;
  if (!flags.decode.empty()) t.decode = flags.decode;
  if (!flags.base.empty()) t.base = flags.base;
  if (flags.start_step >= 0) t.start_step = flags.start_step;
  if (flags.detection_weight >= 0) t.detection_weight = flags.detection_weight;
  if (!flags.process.empty()) t.process = flags.process;
  if (flags.width > 0) t.width = flags.width;
  if (!flags.attention.empty()) t.attention = flags.attention == "on";
  if (flags.min_snr_gamma >= 0) t.min_snr_gamma = flags.min_snr_gamma;
  if (flags.bridge_noise >= 0) t.bridge_noise = flags.bridge_noise;
  if (!flags.x0_loss.empty()) t.x0_loss = flags.x0_loss;
  if (flags.sampling_steps > 0) t.sampling_steps = flags.sampling_steps;
  if (t.process == "regressor") t.sampling_steps = 1;
  if (t.process == "ddpm") t.sampling_steps = std::min(t.sampling_steps, t.start_step + 1);
}

// The detector's config the run trains, validated: --config's, or the init weights' for a
// fusion method or the TCM (with what they train for and the TCM's settings).
pipeline::DetectorConfig TrainedConfig(const TrainFlags& flags, const TrainKind& kind,
                                       const std::string& init) {
  pipeline::DetectorConfig config = kind.fusion
                                        ? pipeline::fusion::LoadMethodWeights(init).config()
                                        : LoadConfigFile<pipeline::DetectorConfig>(flags.config);
  if (kind.tcm) {
    SetTcmConfig(flags, kind, init, &config);
  } else if (kind.fusion) {
    config.trained_for = flags.method;
  }
  // Merged sweeps fill 3-5 times the pillars of one sweep: early fusion's default budget is the
  // one `codiff run` gives the single-sweep detector on merged clouds.
  if (flags.fused && flags.config.empty()) config.grid.max_pillars = 48000;
  config.Validate(flags.config.empty() ? "default detector config" : flags.config);
  return config;
}

// The training settings: --train-config's with --steps and --learning-rate over them, validated.
pipeline::TrainConfig TrainingConfig(const TrainFlags& flags) {
  pipeline::TrainConfig train = LoadConfigFile<pipeline::TrainConfig>(flags.train_config);
  if (flags.steps > 0) train.steps = flags.steps;
  if (flags.learning_rate > 0) train.learning_rate = flags.learning_rate;
  if (flags.ema_decay >= 0) train.ema_decay = flags.ema_decay;
  train.Validate(flags.train_config.empty() ? "default training config" : flags.train_config);
  return train;
}

// One step's losses as the loop reports them: the total, the heatmap's and the box's, and the
// log's columns after the step.
struct LoggedStep {
  double total = 0, heatmap = 0, box = 0;
  std::string row;
};

// Each file of `paths` with a digest of `file_of(path)`'s bytes (when it exists), comma-joined.
std::string FilesWithDigests(const std::vector<std::string>& paths,
                             const std::function<std::string(const std::string&)>& file_of) {
  std::string text;
  for (const std::string& path : paths) {
    const std::string file = file_of(path);
    text += (text.empty() ? "" : ", ") + path;
    if (fs::is_regular_file(file)) {
      text += " (" + (file == path ? "" : fs::path(file).filename().string() + " ") + "fnv1a64 " +
              Fnv1aHex(ReadFileOrThrow(file)) + ")";
    }
  }
  return text;
}

// The caches as a run records them: each one's key digest and size, so that a resume with
// another or a grown cache is refused.
std::string CachesOf(const Caches& caches) {
  std::string text;
  for (const auto& cache : caches) text += (text.empty() ? "" : ", ") + cache->Describe();
  return text;
}

// What draws this run's samples (pipeline::StreamRecord), as its flags name it: the sources
// (a scenario by its bytes too, a dataset by its manifest's), seeds and every setting the
// stream's samples and their order depend on. The detector's config and the TCM's stage the
// checkpoint checks on its own.
pipeline::StreamRecord StreamOf(const TrainFlags& flags, const TrainKind& kind,
                                const pipeline::TrainConfig& train, const Caches& caches) {
  using std::to_string;
  const auto same = [](const std::string& path) { return path; };
  const auto manifest = [](const std::string& dir) { return dir + "/manifest.json"; };
  pipeline::StreamRecord s{{"--scenario", FilesWithDigests(flags.scenarios, same)},
                           {"--data", FilesWithDigests(flags.data, manifest)},
                           {"--pool", to_string(flags.pool)},
                           {"--rare-weight", config::FormatDouble(flags.rare_weight)},
                           {"training config batch_size", to_string(train.batch_size)},
                           {"training config seed", to_string(train.seed)}};
  if (!flags.scenarios.empty()) {
    s.insert(s.end(), {{"--first-seed", to_string(flags.first_seed)},
                       {"--episode-frames", to_string(flags.episode_frames)},
                       {"--scan-every", to_string(flags.scan_every)},
                       {"--rotate-networks", flags.rotate_networks ? "on" : "off"}});
  }
  if (!caches.empty()) s.push_back({"--cache", CachesOf(caches)});
  if (flags.fused) s.push_back({"--fusion-range", config::FormatDouble(flags.fusion_range)});
  if (kind.fusion) {
    const pipeline::CooperativeSampling& c = flags.sampling;
    s.insert(s.end(), {{"--method", flags.method},
                       {"--heads-first", to_string(flags.heads_first)},
                       {"--frozen-senders", flags.frozen_senders ? "on" : "off"},
                       {"--senders", to_string(c.max_senders)},
                       {"--sender-range", config::FormatDouble(c.range)},
                       {"--sigma-min", config::FormatDouble(c.sigma_min)},
                       {"--sigma-max", config::FormatDouble(c.sigma_max)},
                       {"--feature-frame", config::NameOf(c.feature_frame)},
                       {"--delay-max", to_string(100 * c.max_delay_frames)}});
  }
  return s;
}

// The detector's trainer, or the TCM's: the training loop speaks to either through this. Its
// checkpoints record the run's stream (StreamOf), and it resumes only a checkpoint of the same.
class Learner {
 public:
  Learner(pipeline::Detector* detector, const pipeline::TrainConfig& train, const TrainKind& kind,
          const TrainFlags& flags, pipeline::StreamRecord stream)
      : detector_(detector), stream_(std::move(stream)) {
    if (kind.tcm) {
      tcm_ = std::make_unique<pipeline::tcm::TcmTrainer>(detector, train, kind.stage);
    } else {
      detector_trainer_ = std::make_unique<pipeline::DetectorTrainer>(
          detector, train,
          kind.fusion ? pipeline::fusion::MakeTrainingFusion(*detector, flags.method) : nullptr);
      detector_trainer_->TrainHeadsOnlyUntil(flags.heads_first);
      detector_trainer_->TrainSendersEndToEnd(kind.fusion && !flags.frozen_senders);
    }
  }
  std::int64_t step() const { return tcm_ ? tcm_->step() : detector_trainer_->step(); }
  long long trained_parameters() const {
    return static_cast<long long>(tcm_ ? tcm_->trained_parameters() : detector_->parameter_count());
  }
  const char* LogHeader() const {
    return tcm_ ? "step,total,compression,diffusion,heatmap,box,objects,lr,seconds\n"
                : "step,total,heatmap,box,uncertainty,objects,lr,seconds\n";
  }
  void LoadCheckpoint(const std::string& path) {
    tcm_ ? tcm_->LoadCheckpoint(path, stream_) : detector_trainer_->LoadCheckpoint(path, stream_);
  }
  void SaveCheckpoint(const std::string& path) const {
    tcm_ ? tcm_->SaveCheckpoint(path, stream_) : detector_trainer_->SaveCheckpoint(path, stream_);
  }
  void SwapAveragedWeights() {
    if (detector_trainer_) detector_trainer_->SwapAveragedWeights();
  }
  LoggedStep Step(std::vector<pipeline::DetectorSample> batch) {
    std::ostringstream row;
    LoggedStep s;
    if (tcm_) {
      const pipeline::tcm::TcmStepLosses l = tcm_->Step(std::move(batch));
      s.total = l.total, s.heatmap = l.heatmap, s.box = l.box;
      row << l.total << ',' << l.compression << ',' << l.diffusion << ',' << l.heatmap << ','
          << l.box << ',' << l.objects << ',' << l.learning_rate;
    } else {
      const pipeline::StepLosses l = detector_trainer_->Step(std::move(batch));
      s.total = l.total, s.heatmap = l.heatmap, s.box = l.box;
      row << l.total << ',' << l.heatmap << ',' << l.box << ',' << l.uncertainty << ',' << l.objects
          << ',' << l.learning_rate;
    }
    s.row = row.str();
    return s;
  }

 private:
  pipeline::Detector* detector_;
  pipeline::StreamRecord stream_;
  std::unique_ptr<pipeline::DetectorTrainer> detector_trainer_;
  std::unique_ptr<pipeline::tcm::TcmTrainer> tcm_;
};

// A fusion method's or the TCM's samples: each agent of a frame in turn the ego, with its
// senders as `sampling` draws them. Each sample's noise from its own seed, in the stream's
// (deterministic) order. The frames of the last max_delay_frames ticks are kept for delayed
// senders; history-only frames (scanned for them) give no sample of their own.
pipeline::SampleMaker CooperativeSamples(const pipeline::DetectorConfig& config,
                                         const pipeline::CooperativeSampling& sampling,
                                         std::uint64_t seed) {
  auto made = std::make_shared<std::uint64_t>(0);
  const auto kept = static_cast<std::size_t>(sampling.max_delay_frames);
  auto recent = std::make_shared<pipeline::FrameHistory>(kept);
  return [config, sampling, made, recent, kept, seed](const pipeline::CooperativeFrame& frame) {
    if (!recent->empty() && recent->Latest().tick >= frame.tick) {
      *recent = pipeline::FrameHistory(kept);  // new episode
    }
    const std::vector<const pipeline::CooperativeFrame*> past =
        pipeline::PastFrames(*recent, frame.tick, sampling.max_delay_frames);
    std::vector<pipeline::DetectorSample> samples;
    if (!frame.history_only) {
      for (std::size_t a = 0; a < frame.agents.size(); ++a) {
        samples.push_back(pipeline::CooperativeTrainingSample(
            frame, a, config, sampling, seed * 0x9E3779B97F4A7C15ULL + (*made)++, past));
      }
    }
    if (sampling.max_delay_frames > 0) recent->Push(frame);
    return samples;
  };
}

// How the stream makes samples of a frame: cooperative ones for a fusion method or the TCM,
// merged sweeps with --fused, else (empty) each agent's own sweep.
pipeline::SampleMaker SampleMakerOf(const TrainFlags& flags, const TrainKind& kind,
                                    const pipeline::DetectorConfig& config, std::uint64_t seed) {
  if (kind.fusion) {
    pipeline::CooperativeSampling sampling_used = flags.sampling;
    sampling_used.truth = kind.tcm && kind.stage == pipeline::tcm::TcmStage::kDiffusion &&
                          config.tcm.target == "truth";
    if (!(flags.sampling.sigma_min <= flags.sampling.sigma_max)) {
      throw MakeError("--sigma-min: expected at most --sigma-max (", flags.sampling.sigma_max,
                      "), got ", flags.sampling.sigma_min);
    }
    return CooperativeSamples(config, sampling_used, seed);
  }
  if (!flags.fused) return {};
  return [config, range = flags.fusion_range](const pipeline::CooperativeFrame& frame) {
    std::vector<pipeline::DetectorSample> samples;
    for (std::size_t a = 0; a < frame.agents.size(); ++a) {
      samples.push_back(pipeline::FusedTrainingSample(frame, a, config, range));
    }
    return samples;
  };
}

// What the run trains on, for its first line: the fusion method or the TCM stage and its
// senders, or the fused sweeps ("" for the detector alone).
std::string TrainedOn(const TrainFlags& flags, const TrainKind& kind,
                      const pipeline::DetectorConfig& config) {
  if (!kind.fusion) return flags.fused ? ", fused sweeps (early fusion)" : "";
  const pipeline::tcm::TcmConfig& t = config.tcm;
  return ", " +
         (kind.tcm ? "TCM stage " + flags.tcm_stage + " (target " + t.target + ", noised from " +
                         t.noised_from + ", condition " + t.condition + ", compression " +
                         std::to_string(t.compression_rate) + ")"
                   : "feature fusion " + flags.method) +
         " with up to " + std::to_string(flags.sampling.max_senders) + " senders (maps in the " +
         config::NameOf(flags.sampling.feature_frame) + "'s frame)" +
         (flags.sampling.max_delay_frames > 0
              ? ", delays up to " + std::to_string(100 * flags.sampling.max_delay_frames) + " ms"
              : "");
}

// Scores the model on --validate's frames every --validate-every steps (the detector: each
// agent's own sweep, codiff detect's protocol; a fusion method: agent 0 the ego, as codiff run
// fuses, pipeline/cooperative/fusion_validation.h): a row of DIR/validation.csv and its plot
// DIR/validation.png, and DIR/best.pt whenever AP@0.7 is the best so far. With --patience K,
// the run stops once K validations in a row have gained less than --min-gain. A checkpoint is
// saved at every validation, and a run resumed from one reads back the rows up to its step.
class Validation {
 public:
  // Refuses validation episodes that training draws too: one a --cache holds, or one live
  // training reaches (a scenario of the same name, a seed from --first-seed up).
  static void RequireHeldOut(const TrainFlags& flags, const Caches& caches,
                             const pipeline::FrameCache& validation) {
    std::set<std::pair<std::string, std::int64_t>> trained;
    for (const auto& cache : caches) {
      for (const auto& e : cache->episodes()) trained.insert({e.scenario, e.seed});
    }
    std::set<std::string> live;
    for (const std::string& file : flags.scenarios) live.insert(sim::LoadScenario(file).name);
    for (const auto& e : validation.episodes()) {
      if (trained.count({e.scenario, e.seed}) > 0 ||
          (live.count(e.scenario) > 0 && e.seed >= flags.first_seed)) {
        throw MakeError("--validate ", flags.validate, ": episode ", e.scenario, " seed ", e.seed,
                        " is one training draws too; build the held-out frames from other seeds");
      }
    }
  }

  /// What scores the model on the validation cache's frames.
  using Score = std::function<pipeline::ValidationScore(
      const pipeline::Detector&, const std::shared_ptr<const pipeline::FrameCache>&)>;

  /// `unit`: what a scored frame is ("agent-frames", "ego-frames").
  Validation(const TrainFlags& flags, const Caches& caches, std::int64_t step, Score score,
             const char* unit)
      : cache_(pipeline::FrameCache::Open(flags.validate)),
        out_(flags.out + "/"),
        flags_(flags),
        score_(std::move(score)),
        unit_(unit) {
    RequireHeldOut(flags, caches, *cache_);
    std::ifstream csv(out_ + "validation.csv");
    std::string line;
    std::getline(csv, line);  // the header
    while (std::getline(csv, line)) {
      const std::optional<Row> row = Row::Parse(line);
      if (!row || row->step > step) break;
      Add(*row);
    }
  }
  bool Due(std::int64_t step) const { return step % flags_.validate_every == 0; }

  /// Scores and records step `step`; false when --patience says to stop.
  bool Run(const pipeline::Detector& detector, std::int64_t step) {
    const pipeline::ValidationScore v = score_(detector, cache_);
    const bool best =
        Add({step, v.ap50.value_or(0), v.ap70.value_or(0), v.frames, v.boxes, v.seconds});
    if (best) detector.Save(out_ + "best.pt");
    std::string unit = unit_;  // the column of the scored frames: agent_frames or ego_frames
    std::replace(unit.begin(), unit.end(), '-', '_');
    std::string csv = "step,ap50,ap70," + unit + ",boxes,seconds\n";
    std::vector<double> steps, ap50, ap70;
    for (const Row& row : rows_) {
      csv += row.Csv() + "\n";
      steps.push_back(static_cast<double>(row.step));
      ap50.push_back(row.ap50);
      ap70.push_back(row.ap70);
    }
    WriteFileAtomically(out_ + "validation.csv", csv);
    pipeline::WriteLinePlotPng(out_ + "validation.png",
                               {"validation AP (held-out frames of --validate)", "step", "AP"},
                               steps, {{"AP@0.5", ap50}, {"AP@0.7", ap70}});
    std::printf("\nstep %lld: validation AP@0.5 %.3f, AP@0.7 %.3f over %lld %s (%.0f s)%s\n",
                static_cast<long long>(step), rows_.back().ap50, rows_.back().ap70,
                static_cast<long long>(v.frames), unit_, v.seconds,
                best ? ", the best: best.pt" : "");
    return flags_.patience == 0 || since_gain_ < flags_.patience;
  }

 private:
  // One line of validation.csv: the step, its APs, the frames and boxes scored, the seconds.
  struct Row {
    std::int64_t step = 0;
    double ap50 = 0, ap70 = 0;
    std::int64_t frames = 0, boxes = 0;
    double seconds = 0;

    // Empty for a line that is not a whole row (a run cut off while writing it).
    static std::optional<Row> Parse(const std::string& line) {
      Row r;
      long long step = 0, frames = 0, boxes = 0;
      if (std::sscanf(line.c_str(), "%lld,%lf,%lf,%lld,%lld,%lf", &step, &r.ap50, &r.ap70, &frames,
                      &boxes, &r.seconds) != 6) {
        return std::nullopt;
      }
      r.step = step;
      r.frames = frames;
      r.boxes = boxes;
      return r;
    }
    std::string Csv() const {
      return std::to_string(step) + "," + config::FormatDouble(ap50) + "," +
             config::FormatDouble(ap70) + "," + std::to_string(frames) + "," +
             std::to_string(boxes) + "," + config::FormatDouble(seconds);
    }
  };

  // Records a row; true when its AP@0.7 is the best so far (the first always is). Patience
  // counts the rows since one beat the last such reference by --min-gain.
  bool Add(const Row& row) {
    rows_.push_back(row);
    const bool first = rows_.size() == 1;
    if (first || row.ap70 >= reference_ + flags_.min_gain) {
      reference_ = row.ap70;
      since_gain_ = 0;
    } else {
      ++since_gain_;
    }
    const bool best = first || row.ap70 > best_;
    if (best) best_ = row.ap70;
    return best;
  }

  std::shared_ptr<const pipeline::FrameCache> cache_;
  std::string out_;
  const TrainFlags& flags_;
  Score score_;
  const char* unit_;
  std::vector<Row> rows_;
  double best_ = 0.0, reference_ = 0.0;
  int since_gain_ = 0;
};

// --validate's scoring for this run, or null without it. A fusion method's other agents detect
// with the weights the run started from.
std::unique_ptr<Validation> MakeValidation(const TrainFlags& flags, const TrainKind& kind,
                                           const Caches& caches, const std::string& init,
                                           std::int64_t step) {
  if (flags.validate.empty()) return nullptr;
  if (!kind.fusion) {
    return std::make_unique<Validation>(
        flags, caches, step,
        [](const pipeline::Detector& detector,
           const std::shared_ptr<const pipeline::FrameCache>& cache) {
          std::unique_ptr<pipeline::FrameSource> frames = pipeline::AllFrames(cache);
          return pipeline::ValidateDetector(detector, frames.get());
        },
        "agent-frames");
  }
  auto single = std::make_shared<pipeline::Detector>(pipeline::fusion::LoadMethodWeights(init));
  const std::string method = flags.method;
  return std::make_unique<Validation>(
      flags, caches, step,
      [single, method](const pipeline::Detector& trained,
                       const std::shared_ptr<const pipeline::FrameCache>& cache) {
        std::vector<pipeline::ValidationEpisode> episodes;
        for (std::size_t e = 0; e < cache->episodes().size(); ++e) {
          const auto& episode = cache->episodes()[e];
          episodes.push_back({episode.scenario + "-s" + std::to_string(episode.seed),
                              pipeline::EpisodeFrames(cache, e)});
        }
        return pipeline::ValidateFusion(*single, method, trained, std::move(episodes));
      },
      "ego-frames");
}

// --resume needs OUT/checkpoint.pt.
void RequireCheckpointToResume(const TrainFlags& flags) {
  const std::string path = flags.out + "/checkpoint.pt";
  if (flags.resume && !fs::is_regular_file(path)) {
    throw MakeError("--resume: ", path, " does not exist (drop --resume to start afresh)");
  }
}

// A chunk's end (--minutes) before --steps.
void SayStoppedAfterMinutes(double minutes, std::int64_t step) {
  std::printf(
      "\nstopped after --minutes %g at step %lld (checkpoint saved): the same command with "
      "--resume goes on\n",
      minutes, static_cast<long long>(step));
}

// The stream's samples, drawn on its own thread ahead of the learner or in turns with it.
using NextSample = std::function<pipeline::DetectorSample()>;

// Steps until train.steps: each a batch of the stream's next samples, a line of log.csv and the
// progress bar; checkpoint and weights every --checkpoint-every steps and at the end.
void TrainSteps(const TrainFlags& flags, const pipeline::TrainConfig& train, const NextSample& next,
                const pipeline::Detector& detector, Learner* learner, std::ofstream* log,
                Validation* validation) {
  const std::string out = flags.out + "/";
  ProgressBar progress("train", train.steps);
  const auto start = std::chrono::steady_clock::now();
  double smoothed = 0.0;
  while (learner->step() < train.steps) {
    std::vector<pipeline::DetectorSample> batch;
    batch.reserve(static_cast<std::size_t>(train.batch_size));
    for (int b = 0; b < train.batch_size; ++b) batch.push_back(next());
    const LoggedStep s = learner->Step(std::move(batch));
    smoothed = smoothed == 0.0 ? s.total : 0.98 * smoothed + 0.02 * s.total;
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    *log << learner->step() << ',' << s.row << ',' << seconds << '\n';
    char note[96];
    std::snprintf(note, sizeof(note), "loss %.3f (heatmap %.3f box %.3f)", smoothed, s.heatmap,
                  s.box);
    progress.Update(learner->step(), note);
    // A validation's rows and best.pt match a checkpoint of the same step, so a resume from it
    // continues them. What the run writes out and validates is the moving average, if it keeps
    // one; the checkpoint holds the live weights beside it.
    const bool validated = validation != nullptr && validation->Due(learner->step());
    const bool out_of_time = flags.minutes > 0 && seconds >= 60.0 * flags.minutes;
    const bool save = learner->step() % flags.checkpoint_every == 0 ||
                      learner->step() == train.steps || validated || out_of_time;
    bool go_on = true;
    if (save) {
      log->flush();
      learner->SaveCheckpoint(out + "checkpoint.pt");
      learner->SwapAveragedWeights();
      detector.Save(out + "detector.pt");
      if (validated) go_on = validation->Run(detector, learner->step());
      learner->SwapAveragedWeights();
    }
    if (!go_on) {
      std::printf("stopped at step %lld: %d validations without a gain of %g in AP@0.7\n",
                  static_cast<long long>(learner->step()), flags.patience, flags.min_gain);
      break;
    }
    if (out_of_time && learner->step() < train.steps) {
      SayStoppedAfterMinutes(flags.minutes, learner->step());
      break;
    }
  }
  progress.Finish();
}

// Replays the deterministic stream to where the resumed checkpoint left off, at `step`.
void Replay(std::int64_t step, int batch_size, const NextSample& next) {
  ProgressBar replay("replay", step * batch_size);
  for (std::int64_t i = 0; i < step * batch_size; ++i) {
    next();
    replay.Update(i + 1);
  }
  replay.Finish();
}

// The detector of `config` with its method's layers, from the init weights unless resuming (a
// resumed run takes its checkpoint's instead).
std::unique_ptr<pipeline::Detector> StartingDetector(const pipeline::DetectorConfig& config,
                                                     const pipeline::TrainConfig& train,
                                                     const std::string& init, bool resume) {
  auto detector =
      std::make_unique<pipeline::Detector>(config, static_cast<std::uint64_t>(train.seed));
  pipeline::fusion::AttachMethodLayers(detector.get());
  if (!init.empty() && !resume) {
    detector->CopyWeightsFrom(pipeline::fusion::LoadMethodWeights(init), init);
  }
  return detector;
}

void RunLatentTrain(const TrainFlags& flags, const TrainKind& kind);

void RunTrain(const TrainFlags& flags) {
  CheckSources(flags);
  const TrainKind kind = KindOf(flags);
  if (!flags.latents.empty()) {
    RunLatentTrain(flags, kind);
    return;
  }
  const std::string init = InitWeights(flags, kind);
  const pipeline::DetectorConfig config = TrainedConfig(flags, kind, init);
  const pipeline::TrainConfig train = TrainingConfig(flags);
  pipeline::SetDetectorThreads(flags.threads);
  const std::string out = flags.out + "/";
  RequireCheckpointToResume(flags);
  const Caches caches = OpenCaches(flags.caches);
  const std::unique_ptr<pipeline::Detector> detector =
      StartingDetector(config, train, init, flags.resume);
  Learner learner(detector.get(), train, kind, flags, StreamOf(flags, kind, train, caches));
  // The checkpoint first: one of another run is refused before the configs beside it change.
  if (flags.resume) learner.LoadCheckpoint(out + "checkpoint.pt");
  const std::unique_ptr<Validation> validation =
      MakeValidation(flags, kind, caches, init, learner.step());
  fs::create_directories(flags.out);
  WriteFileAtomically(out + "detector_config.yaml", pipeline::DetectorConfigToYaml(config));
  WriteFileAtomically(out + "train_config.yaml", config::YamlWriter::WriteStruct(train));
  const auto seed = static_cast<std::uint64_t>(train.seed);
  pipeline::SampleMaker make_samples = SampleMakerOf(flags, kind, config, seed);
  pipeline::TrainingStream stream(EpisodeMaker(flags, caches, config, seed), config, flags.pool,
                                  seed + 17, flags.rare_weight, std::move(make_samples));
  // Simulation on its own thread ahead of the learner, or in turns with it (--ahead 0).
  std::unique_ptr<pipeline::AheadStream> ahead;
  if (flags.ahead > 0) ahead = std::make_unique<pipeline::AheadStream>(&stream, flags.ahead);
  const NextSample next = [&] { return ahead ? ahead->Next() : stream.Next(); };
  if (flags.resume) Replay(learner.step(), train.batch_size, next);
  const std::string from = !caches.empty()           ? "frame caches"
                           : flags.scenarios.empty() ? "datasets"
                                                     : "live simulation (first seed " +
                                                           std::to_string(flags.first_seed) + ")";
  std::printf("training %lld parameters, %d steps x batch %d, from %s%s%s%s\n",
              learner.trained_parameters(), train.steps, train.batch_size, from.c_str(),
              TrainedOn(flags, kind, config).c_str(), init.empty() ? "" : ", starting from ",
              init.c_str());
  std::ofstream log(out + "log.csv", learner.step() > 0 ? std::ios::app : std::ios::trunc);
  if (learner.step() == 0) log << learner.LogHeader();
  TrainSteps(flags, train, next, *detector, &learner, &log, validation.get());
  std::printf("frames simulated/read %lld in %lld episodes; wrote %sdetector.pt (%.2f MB)\n",
              static_cast<long long>(stream.frames()), static_cast<long long>(stream.episodes()),
              out.c_str(), fs::file_size(out + "detector.pt") / 1e6);
}

// The denoiser's steps on a latent level until train.steps or --minutes: log.csv per step;
// every --checkpoint-every steps and at the end a checkpoint, detector.pt (the moving average)
// and, with a held-out level, a row of validation.csv: the arm's loss and how far the run-time
// sample lies from E(truth) against E(base), on its first 64 records.
void LatentSteps(const TrainFlags& flags, const pipeline::TrainConfig& train,
                 const pipeline::StreamRecord& stream, const pipeline::tcm::LatentLevel* held_out,
                 const pipeline::Detector& detector, pipeline::tcm::LatentTrainer* trainer) {
  const std::string out = flags.out + "/";
  const bool fresh = trainer->step() == 0;
  std::ofstream log(out + "log.csv", fresh ? std::ios::trunc : std::ios::app);
  if (fresh) log << "step,loss,lr,data_s,step_s,seconds\n";
  std::ofstream validation;
  if (held_out != nullptr) {
    validation.open(out + "validation.csv", fresh ? std::ios::trunc : std::ios::app);
    if (fresh) validation << "step,loss,sample_error,base_error,ratio\n";
  }
  ProgressBar progress("train", train.steps);
  const auto start = std::chrono::steady_clock::now();
  double smoothed = 0.0;
  while (trainer->step() < train.steps) {
    const pipeline::tcm::LatentStepLoss l = trainer->Step();
    smoothed = smoothed == 0.0 ? l.loss : 0.98 * smoothed + 0.02 * l.loss;
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    log << trainer->step() << ',' << l.loss << ',' << l.learning_rate << ',' << l.data_seconds
        << ',' << l.step_seconds << ',' << seconds << '\n';
    char note[64];
    std::snprintf(note, sizeof(note), "loss %.4f", smoothed);
    progress.Update(trainer->step(), note);
    const bool out_of_time = flags.minutes > 0 && seconds >= 60.0 * flags.minutes;
    if (trainer->step() % flags.checkpoint_every != 0 && trainer->step() != train.steps &&
        !out_of_time) {
      continue;
    }
    log.flush();
    trainer->SaveCheckpoint(out + "checkpoint.pt", stream);
    trainer->SwapAveragedWeights();
    detector.Save(out + "detector.pt");
    if (held_out != nullptr) {
      const pipeline::tcm::LatentValidation v = trainer->Validate(*held_out, 64);
      validation << trainer->step() << ',' << v.loss << ',' << v.sample_error << ',' << v.base_error
                 << ',' << v.ratio() << std::endl;
    }
    trainer->SwapAveragedWeights();
    if (out_of_time && trainer->step() < train.steps) {
      SayStoppedAfterMinutes(flags.minutes, trainer->step());
      break;
    }
  }
  progress.Finish();
}

// `train tcm --stage diffusion --latents DIR`: the denoiser afresh on a latent level.
void RunLatentTrain(const TrainFlags& flags, const TrainKind& kind) {
  const std::string init = InitWeights(flags, kind);
  const pipeline::DetectorConfig config = TrainedConfig(flags, kind, init);
  const pipeline::TrainConfig train = TrainingConfig(flags);
  pipeline::SetDetectorThreads(flags.threads);
  const std::string out = flags.out + "/";
  RequireCheckpointToResume(flags);
  const std::unique_ptr<pipeline::Detector> detector =
      StartingDetector(config, train, init, /*resume=*/false);
  const auto level = pipeline::tcm::LatentLevel::Open(flags.latents, *detector);
  const auto held_out = flags.validate_latents.empty()
                            ? nullptr
                            : pipeline::tcm::LatentLevel::Open(flags.validate_latents, *detector);
  pipeline::tcm::LatentTrainer trainer(detector.get(), train, level, flags.crop, flags.oversample);
  const pipeline::StreamRecord stream{{"--latents", level->digest()},
                                      {"training config seed", std::to_string(train.seed)},
                                      {"--crop", std::to_string(flags.crop)},
                                      {"--oversample", config::FormatDouble(flags.oversample)}};
  if (flags.resume) trainer.LoadCheckpoint(out + "checkpoint.pt", stream);
  fs::create_directories(flags.out);
  WriteFileAtomically(out + "detector_config.yaml", pipeline::DetectorConfigToYaml(config));
  WriteFileAtomically(out + "train_config.yaml", config::YamlWriter::WriteStruct(train));
  const pipeline::tcm::TcmConfig& t = config.tcm;
  std::printf(
      "training %lld denoiser parameters, %d steps x batch %d of %d x %d crops, from %s; "
      "process %s, condition %s, target %s, width %d, attention %s, starting from %s\n",
      static_cast<long long>(trainer.trained_parameters()), train.steps, train.batch_size,
      flags.crop, flags.crop, level->Describe().c_str(), t.process.c_str(), t.condition.c_str(),
      t.target.c_str(), t.width, t.attention ? "on" : "off", init.c_str());
  LatentSteps(flags, train, stream, held_out.get(), *detector, &trainer);
  std::printf("wrote %sdetector.pt\n", out.c_str());
}

// What `train fusion` trains: every feature method with weights of its own but CoDiff's (`train
// tcm`); fcooper-mc runs on fcooper's.
std::vector<std::string> FusionTrainedMethods() {
  std::vector<std::string> methods;
  for (const std::string& m : pipeline::fusion::IntermediateMethods()) {
    const pipeline::MethodInfo* info = pipeline::FindCooperativeMethod(m);
    if (!pipeline::fusion::UsesTcm(m) && info != nullptr && info->weights_of.empty()) {
      methods.push_back(m);
    }
  }
  return methods;
}

// The options `train detector` and `train fusion` share.
void AddCommonOptions(CLI::App* cmd, TrainFlags* flags) {
  cmd->add_option("--scenario", flags->scenarios, "scenario YAML(s) to simulate on the fly");
  cmd->add_option("--data", flags->data, "OPV2V-format scenario folder(s) instead");
  CLI::Option* cache =
      cmd->add_option("--cache", flags->caches,
                      "frame cache folder(s) instead (codiff cache build; the episodes' seeds "
                      "and scanning are the cache's)");
  cmd->add_option("--out", flags->out, "output folder")->required();
  cmd->add_option("--train-config", flags->train_config, "training config YAML");
  cmd->add_option("--steps", flags->steps, "optimiser steps (overrides the training config)")
      ->check(IntAtLeast(1));
  cmd->add_option("--first-seed", flags->first_seed, "seed of the first simulated episode")
      ->check(Seed())
      ->excludes(cache);
  cmd->add_option("--episode-frames", flags->episode_frames, "ticks per simulated episode")
      ->check(IntAtLeast(1))
      ->excludes(cache);
  cmd->add_option("--scan-every", flags->scan_every, "scan every N-th tick")
      ->check(IntAtLeast(1))
      ->excludes(cache);
  cmd->add_option("--pool", flags->pool, "samples kept for shuffling")->check(IntAtLeast(1));
  cmd->add_option("--checkpoint-every", flags->checkpoint_every, "steps between checkpoints")
      ->check(IntAtLeast(1));
  cmd->add_option("--threads", flags->threads, "libtorch threads")->check(IntAtLeast(1));
  cmd->add_option("--ahead", flags->ahead,
                  "samples simulated ahead on a second thread (0: simulate and learn in turns)")
      ->check(IntAtLeast(0));
  cmd->add_option("--rare-weight", flags->rare_weight,
                  "draw samples holding trucks, buses or two-wheelers this much more often")
      ->check(PositiveReal());
  cmd->add_flag("--resume", flags->resume, "continue from DIR/checkpoint.pt");
  cmd->add_option("--minutes", flags->minutes,
                  "stop after this many minutes of steps, with a checkpoint to --resume from "
                  "(a chunk of a longer run; 0: run to --steps)")
      ->check(NonNegativeReal());
  cmd->add_flag("--rotate-networks", flags->rotate_networks,
                "turn each episode's road network by its own whole-degree angle in [-180, 180)")
      ->excludes(cache);
  cmd->add_option("--init", flags->init,
                  "start from these weights (a fine-tune; same grid, network and head, any "
                  "pillar budget)");
  cmd->add_option("--learning-rate", flags->learning_rate,
                  "peak learning rate (overrides the training config)")
      ->check(PositiveReal());
}

// The options of `train fusion` and `train tcm` that draw cooperative samples.
void AddSamplingOptions(CLI::App* cmd, TrainFlags* flags) {
  cmd->add_option("--senders", flags->sampling.max_senders, "nearest senders per sample")
      ->check(IntAtLeast(0));
  cmd->add_option("--sender-range", flags->sampling.range, "m: senders farther are left out")
      ->check(PositiveReal());
  cmd->add_option("--sigma-min", flags->sampling.sigma_min,
                  "pose noise of a sample: sigma drawn in [min, max] (m = degrees)")
      ->check(NonNegativeReal());
  cmd->add_option("--sigma-max", flags->sampling.sigma_max, "see --sigma-min")
      ->check(NonNegativeReal());
  cmd->add_option("--feature-frame", flags->sampling.feature_frame,
                  "the frame each sender's sweep is encoded in: ego (moved by its believed pose "
                  "first, as codiff run's default) or sender (its own, warped)")
      ->transform(Named<pipeline::FeatureFrame>());
  cmd->add_option_function<int>(
         "--delay-max", [flags](int ms) { flags->sampling.max_delay_frames = ms / 100; },
         "ms: each sender's message is of a tick k frames of 100 ms earlier, k uniform in "
         "0..MS // 100 (default 0; train tcm: 100)")
      ->check(IntAtLeast(0));
}

// The options only `train detector` has: its config and early fusion's merged sweeps.
void AddDetectorOptions(CLI::App* cmd, TrainFlags* flags) {
  cmd->add_option("--config", flags->config, "detector config YAML (default: built-in)");
  cmd->add_flag("--fused", flags->fused,
                "early fusion: each sample is an agent's sweep merged with those of the agents "
                "within --fusion-range (true poses)");
  cmd->add_option("--fusion-range", flags->fusion_range, "m, with --fused (0: every agent)")
      ->check(NonNegativeReal());
}

// The options of `train detector` and `train fusion` (not yet `train tcm`): the weights'
// moving average and the held-out frames that watch the run.
void AddAveragingAndValidationOptions(CLI::App* cmd, TrainFlags* flags) {
  cmd->add_option("--ema-decay", flags->ema_decay,
                  "decay of the weights' moving average, which the run writes out and validates "
                  "(e.g. 0.999; overrides the training config; 0: none)")
      ->check(CLI::Range(0.0, 0.99999));
  cmd->add_option("--validate", flags->validate,
                  "frame cache of held-out seeds (codiff cache build) to score the model on: "
                  "OUT/validation.csv, validation.png, best.pt");
  cmd->add_option("--validate-every", flags->validate_every,
                  "steps between validations (default 1000)")
      ->check(IntAtLeast(1));
  cmd->add_option("--patience", flags->patience,
                  "stop after this many validations in a row without a gain of --min-gain in "
                  "AP@0.7 (over the last validation that gained it; default 0: never)")
      ->check(IntAtLeast(0));
  cmd->add_option("--min-gain", flags->min_gain, "see --patience (default 0.005)")
      ->check(NonNegativeReal());
}

// The options of `train tcm` for the denoiser's arms and their training on a latent level.
void AddLatentOptions(CLI::App* cmd, TrainFlags* flags) {
  cmd->add_option("--process", flags->process,
                  "what carries E(base) to the clean latent: ddpm (epsilon-prediction, the "
                  "paper's; default), bridge (x0-prediction from E(base), --sampling-steps "
                  "steps) or regressor (one deterministic call); bridge and regressor train on "
                  "--latents")
      ->check(OneOf(pipeline::tcm::Processes()));
  cmd->add_option("--width", flags->width, "the denoiser UNet's base width (default 32)")
      ->check(IntAtLeast(4));
  cmd->add_option("--attention", flags->attention,
                  "self-attention at the denoiser's lowest resolution: on | off (default off)")
      ->check(OneOf({"on", "off"}));
  cmd->add_option("--sampling-steps", flags->sampling_steps,
                  "k: the sampler's steps the weights run by default")
      ->check(IntAtLeast(1));
  cmd->add_option("--min-snr-gamma", flags->min_snr_gamma,
                  "gamma of min-SNR weighting of the ddpm loss on --latents (0: unweighted)")
      ->check(NonNegativeReal());
  cmd->add_option("--bridge-noise", flags->bridge_noise,
                  "eta: the bridge's noise is eta sqrt(s (1 - s)) (default 0.2)")
      ->check(NonNegativeReal());
  cmd->add_option("--x0-loss", flags->x0_loss,
                  "the bridge's and regressor's error on --latents: latent (default) or decoded "
                  "(through the frozen decoder: the map the heads read)")
      ->check(OneOf({"latent", "decoded"}));
  CLI::Option* latents = cmd->add_option(
      "--latents", flags->latents,
      "train stage diffusion's denoiser afresh on this latent level (codiff cache latents) "
      "instead of samples");
  cmd->add_option("--validate-latents", flags->validate_latents,
                  "a latent level of held-out seeds: OUT/validation.csv at every checkpoint")
      ->needs(latents);
  cmd->add_option("--crop", flags->crop, "latent cells a side of each training crop (default 64)")
      ->check(IntAtLeast(4))
      ->needs(latents);
  cmd->add_option("--oversample", flags->oversample,
                  "share of crops centred where E(base) and E(truth) differ (default 0.5)")
      ->check(CLI::Range(0.0, 1.0))
      ->needs(latents);
  cmd->add_option("--ema-decay", flags->ema_decay,
                  "decay of the denoiser's moving average on --latents, which the run writes "
                  "out (e.g. 0.999; 0: none)")
      ->check(CLI::Range(0.0, 0.99999))
      ->needs(latents);
}

// The options only `train tcm` has: the stage and the TCM's settings.
void AddTcmOptions(CLI::App* cmd, TrainFlags* flags) {
  cmd->add_option("--stage", flags->tcm_stage, "ae, then diffusion, then finetune")
      ->required()
      ->check(OneOf(pipeline::tcm::TcmStageNames()));
  cmd->add_option("--compression-rate", flags->compression_rate,
                  "tau: latent channels = feature channels / tau (default 32)")
      ->check(IntAtLeast(1));
  cmd->add_option("--condition", flags->condition, "how the denoiser reads the agents' latents")
      ->check(OneOf(pipeline::tcm::ConditionModes()));
  cmd->add_option("--target", flags->target,
                  "the clean latent of stage diffusion: fused (the messages' base fusion) or "
                  "truth (senders' sweeps of tick t, true poses)")
      ->check(OneOf(pipeline::tcm::TcmTargets()));
  cmd->add_option("--noised-from", flags->noised_from,
                  "what stage diffusion noises into the denoiser's input: target (the clean "
                  "latent, at steps 0..t_start: DDPM's, default) or base (the base fusion's "
                  "latent at t_start, as a 1-step run starts; it learns the noise whose step "
                  "lands on the target)")
      ->check(OneOf(pipeline::tcm::NoisedFrom()));
  cmd->add_option("--decode", flags->decode,
                  "how the sampled latent becomes the map: full (D(z), default) or residual "
                  "(base + D(z) - D(E(base)))")
      ->check(OneOf(pipeline::tcm::DecodeModes()));
  cmd->add_option("--base", flags->base,
                  "the base fusion the TCM corrects: observed (AttFuse over the agents whose "
                  "sweep observed the cell; default for fresh weights and for weights stored "
                  "before the setting, which trained on all) or all (AttFuse over every agent)")
      ->check(OneOf(pipeline::tcm::BaseFusions()));
  cmd->add_option("--start-step", flags->start_step,
                  "t_start: sampling starts from the base latent noised to this step (default "
                  "250 of 1000)")
      ->check(IntAtLeast(0));
  cmd->add_option("--detection-weight", flags->detection_weight,
                  "lambda of the detection loss in stages ae and diffusion (default 0.5)")
      ->check(NonNegativeReal());
}

}  // namespace

void AddTrainCommand(CLI::App* app) {
  CLI::App* train = app->add_subcommand("train", "Train a network");
  train->require_subcommand(1);
  auto detector = std::make_shared<TrainFlags>();
  CLI::App* cmd = train->add_subcommand("detector", "Train the PointPillars detector");
  AddCommonOptions(cmd, detector.get());
  AddDetectorOptions(cmd, detector.get());
  AddAveragingAndValidationOptions(cmd, detector.get());
  cmd->callback([detector] { RunTrain(*detector); });

  auto fusion = std::make_shared<TrainFlags>();
  cmd = train->add_subcommand("fusion", "Fine-tune the detector for a feature-fusion method");
  AddCommonOptions(cmd, fusion.get());
  cmd->add_option("--method", fusion->method, "the feature-fusion method")
      ->required()
      ->check(OneOf(FusionTrainedMethods()));
  cmd->add_option("--heads-first", fusion->heads_first,
                  "steps in which only the heads learn, the encoder frozen (default 300)")
      ->check(IntAtLeast(0));
  cmd->add_flag("--frozen-senders", fusion->frozen_senders,
                "encode the senders without gradients, as at run time (default: end to end, "
                "the senders' sweeps in the ego's training batch)");
  AddSamplingOptions(cmd, fusion.get());
  AddAveragingAndValidationOptions(cmd, fusion.get());
  cmd->callback([fusion] { RunTrain(*fusion); });

  auto tcm = std::make_shared<TrainFlags>();
  tcm->sampling.max_delay_frames = 1;  // the paper's training: 100 ms
  cmd = train->add_subcommand(
      "tcm", "Train CoDiff's Time Calibration Module, one stage at a time, over AttFuse");
  AddCommonOptions(cmd, tcm.get());
  AddSamplingOptions(cmd, tcm.get());
  AddTcmOptions(cmd, tcm.get());
  AddLatentOptions(cmd, tcm.get());
  cmd->callback([tcm] { RunTrain(*tcm); });
}

}  // namespace codiff::tools
