// codiff cache build --scenario FILE... --out DIR [--first-seed S] [--episodes N]
//                    [--episode-frames N] [--scan-every N] [--history H] [--rotate-networks]
//                    [--minutes M]
// codiff cache check DIR
// The training cache (pipeline/cache/frame_cache.h): `build` simulates training episodes once
// into DIR (episode i: scenario i mod n, seed S + i, as `codiff train` draws them live), keeping
// the episodes already there, and prints MB and seconds per frame; `check` prints the key in
// clear and the totals, and reads every record of every episode, naming any damaged one (exit 1).
// `codiff train ... --cache DIR` trains on it.
//
// codiff cache latents --cache DIR... --out DIR [--weights W] [--records N] [--seed S]
//                      [--sigma-min A --sigma-max B] [--delay-max MS] [--senders N] [--minutes M]
// The latent level of frame caches (pipeline/tcm/latent_level.h): each record one ego-frame's
// latents under the weights' frozen encoder, base fusion and codec (default: the shipped
// codiff's), resumable shard by shard; `codiff train tcm --stage diffusion --latents DIR` trains
// the denoiser on it.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/cache/episode_file.h"
#include "pipeline/cache/frame_cache.h"
#include "pipeline/detector/detector.h"
#include "pipeline/fusion/intermediate.h"
#include "pipeline/tcm/latent_level.h"
#include "sim/base/error.h"
#include "sim/base/progress.h"
#include "sim/scenario.h"
#include "tools/commands.h"
#include "tools/flags.h"
#include "tools/shipped.h"

namespace codiff::tools {

namespace {

struct CacheBuildFlags {
  std::vector<std::string> scenarios;
  std::string out;
  pipeline::BuildSpec spec;  ///< its scenarios loaded from `scenarios`
  double minutes = 0.0;
  CacheBuildFlags() { spec.episodes = 4; }
};

void RunCacheBuild(const CacheBuildFlags& flags) {
  pipeline::BuildSpec spec = flags.spec;
  for (const std::string& file : flags.scenarios) {
    sim::Scenario s = sim::LoadScenario(file);
    s.frames = spec.episode_frames;
    sim::Validate(s);
    spec.scenarios.push_back(std::move(s));
  }
  const pipeline::BuildReport r =
      pipeline::BuildPoints(flags.out, spec, {}, 60.0 * flags.minutes,
                            [](const std::string& line) { std::printf("%s\n", line.c_str()); });
  const auto cache = pipeline::FrameCache::Open(flags.out);
  std::printf("%s: built %d episodes, kept %d", flags.out.c_str(), r.built, r.kept);
  if (r.built > 0) {
    std::printf(
        "; built %lld frames (%lld scans with history), %lld agent-frames, %.1f s "
        "(%.2f s per frame), %.0f MB (%.2f MB per agent-frame)",
        static_cast<long long>(r.evaluated), static_cast<long long>(r.records),
        static_cast<long long>(r.agent_frames), r.seconds,
        r.seconds / static_cast<double>(std::max<std::int64_t>(r.evaluated, 1)), r.bytes / 1e6,
        r.bytes / 1e6 / static_cast<double>(std::max<std::int64_t>(r.agent_frames, 1)));
  }
  std::printf("\n%s, %.0f MB\n", cache->Describe().c_str(), cache->bytes() / 1e6);
  if (static_cast<std::int64_t>(cache->episodes().size()) < spec.episodes) {
    std::printf("stopped after --minutes %g: run the same command again to go on\n", flags.minutes);
  }
}

int RunCacheCheck(const std::string& dir) {
  const auto cache = pipeline::FrameCache::Open(dir);
  std::printf("%s\nkey (digest %s):\n", cache->Describe().c_str(), cache->digest().c_str());
  for (const auto& [field, value] : cache->key()) {
    std::printf("  %-28s %s\n", field.c_str(), value.c_str());
  }
  std::int64_t records = 0;
  for (const auto& e : cache->episodes()) records += static_cast<std::int64_t>(e.ticks.size());
  ProgressBar progress("check", records);
  int damaged = 0;
  std::int64_t done = 0;
  for (const auto& e : cache->episodes()) {
    pipeline::EpisodeReader reader(e.file);
    for (std::size_t r = 0; r < reader.records(); ++r) {
      try {
        reader.Read(r);
      } catch (const Error& error) {
        std::fprintf(stderr, "\n%s\n", error.what());
        ++damaged;
      }
      progress.Update(++done);
    }
  }
  progress.Finish();
  std::printf("%lld records in %zu episodes, %.0f MB: %d damaged\n",
              static_cast<long long>(records), cache->episodes().size(), cache->bytes() / 1e6,
              damaged);
  return damaged == 0 ? 0 : 1;
}

struct LatentFlags {
  pipeline::tcm::LatentSpec spec;
  std::string out, weights;
  double minutes = 0.0;
  int threads = 2;
  LatentFlags() {
    spec.records = 3000;
    spec.sampling.sigma_min = 0.0;
    spec.sampling.sigma_max = 0.8;
    spec.sampling.max_delay_frames = 1;
  }
};

void RunCacheLatents(const LatentFlags& flags) {
  if (!(flags.spec.sampling.sigma_min <= flags.spec.sampling.sigma_max)) {
    throw MakeError("--sigma-min: expected at most --sigma-max (", flags.spec.sampling.sigma_max,
                    "), got ", flags.spec.sampling.sigma_min);
  }
  for (const std::string& dir : flags.spec.caches) {
    const auto cache = pipeline::FrameCache::Open(dir);
    if (cache->history_ticks() < flags.spec.sampling.max_delay_frames) {
      throw MakeError(dir, ": ", cache->history_ticks(), " history ticks per frame; --delay-max ",
                      100 * flags.spec.sampling.max_delay_frames, " needs ",
                      flags.spec.sampling.max_delay_frames);
    }
  }
  const std::string weights =
      flags.weights.empty() ? FindShippedWeights("fusion_codiff.pt") : flags.weights;
  if (weights.empty())
    throw MakeError("cache latents: no shipped fusion_codiff.pt; give --weights");
  pipeline::SetDetectorThreads(flags.threads);
  pipeline::Detector detector = pipeline::fusion::LoadMethodWeights(weights);
  ProgressBar progress("latents", flags.spec.records);
  const pipeline::tcm::LatentBuildReport r =
      pipeline::tcm::BuildLatents(&detector, flags.spec, flags.out, 60.0 * flags.minutes,
                                  [&progress](std::int64_t done) { progress.Update(done); });
  progress.Finish();
  std::printf("%s: built %lld records, kept %lld", flags.out.c_str(),
              static_cast<long long>(r.built), static_cast<long long>(r.kept));
  if (r.built > 0) {
    std::printf("; %.1f s (%.3f s per record), %.0f MB (%.2f MB per record)", r.seconds,
                r.seconds / static_cast<double>(r.built), r.bytes / 1e6,
                r.bytes / 1e6 / static_cast<double>(r.built));
  }
  std::printf("\nover %s\n", weights.c_str());
  if (r.built + r.kept < flags.spec.records) {
    std::printf("stopped after --minutes %g: run the same command again to go on\n", flags.minutes);
  }
}

void AddLatentsCommand(CLI::App* cache) {
  auto flags = std::make_shared<LatentFlags>();
  CLI::App* latents = cache->add_subcommand(
      "latents",
      "Compute a frame cache's latent level for the TCM's denoiser (resumable, grows with "
      "--records)");
  latents->add_option("--cache", flags->spec.caches, "level-1 frame cache folder(s)")->required();
  latents->add_option("--out", flags->out, "the latent level's folder")->required();
  latents->add_option("--weights", flags->weights,
                      "codiff weights whose encoder, base fusion and codec make the records "
                      "(default: the shipped ones)");
  latents->add_option("--records", flags->spec.records, "ego-frames (default 3000)")
      ->check(IntAtLeast(1));
  latents->add_option("--seed", flags->spec.seed, "the records' draws (default 7)")->check(Seed());
  latents->add_option("--records-per-shard", flags->spec.records_per_shard, "default 64")
      ->check(IntAtLeast(1));
  latents->add_option("--senders", flags->spec.sampling.max_senders, "nearest senders (default 4)")
      ->check(IntAtLeast(0));
  latents
      ->add_option("--sigma-min", flags->spec.sampling.sigma_min,
                   "pose noise: sigma uniform in [min, max] (m = degrees; default 0 .. 0.8)")
      ->check(NonNegativeReal());
  latents->add_option("--sigma-max", flags->spec.sampling.sigma_max, "see --sigma-min")
      ->check(NonNegativeReal());
  latents
      ->add_option_function<int>(
          "--delay-max",
          [f = flags.get()](int ms) { f->spec.sampling.max_delay_frames = ms / 100; },
          "ms: each sender's message is k ticks of 100 ms old, k uniform in 0..MS // 100 "
          "(default 100; the caches need --history MS // 100)")
      ->check(IntAtLeast(0));
  latents->add_option("--threads", flags->threads, "libtorch threads (default 2)")
      ->check(IntAtLeast(1));
  latents
      ->add_option("--minutes", flags->minutes,
                   "stop at the first shard boundary after this long (0: build all)")
      ->check(NonNegativeReal());
  latents->callback([flags] { RunCacheLatents(*flags); });
}

}  // namespace

void AddCacheCommand(CLI::App* app) {
  CLI::App* cache = app->add_subcommand("cache", "Build or check a training cache of frames");
  cache->require_subcommand(1);
  auto flags = std::make_shared<CacheBuildFlags>();
  CLI::App* build = cache->add_subcommand(
      "build", "Simulate training episodes once into a cache (resumable, grows with --episodes)");
  build->add_option("--scenario", flags->scenarios, "scenario YAML(s), in turn per episode")
      ->required();
  build->add_option("--out", flags->out, "the cache folder")->required();
  build->add_option("--first-seed", flags->spec.first_seed, "seed of episode 0 (default 1000)")
      ->check(Seed());
  build->add_option("--episodes", flags->spec.episodes, "episodes in the cache (default 4)")
      ->check(IntAtLeast(1));
  build
      ->add_option("--episode-frames", flags->spec.episode_frames,
                   "ticks per episode (default 300)")
      ->check(IntAtLeast(1));
  build->add_option("--scan-every", flags->spec.scan_every, "scan every N-th tick (default 5)")
      ->check(IntAtLeast(1));
  build
      ->add_option("--history", flags->spec.history_ticks,
                   "ticks scanned before each scanned one, for delayed senders: --delay-max "
                   "MS of training needs MS / 100 (default 0)")
      ->check(IntAtLeast(0));
  build->add_flag("--rotate-networks", flags->spec.rotate_networks,
                  "turn each episode's road network by its own whole-degree angle");
  build
      ->add_option("--minutes", flags->minutes,
                   "stop at the first episode boundary after this long (0: build all)")
      ->check(NonNegativeReal());
  build->callback([flags] { RunCacheBuild(*flags); });

  auto dir = std::make_shared<std::string>();
  CLI::App* check = cache->add_subcommand(
      "check", "Print a cache's key and totals and read every record (exit 1 if any is damaged)");
  check->add_option("dir", *dir, "the cache folder")->required();
  check->callback([dir] {
    if (RunCacheCheck(*dir) != 0) throw Error(*dir + ": damaged records (listed above)");
  });
  AddLatentsCommand(cache);
}

}  // namespace codiff::tools
