// codiff cache build --scenario FILE... --out DIR [--first-seed S] [--episodes N]
//                    [--episode-frames N] [--scan-every N] [--history H] [--rotate-networks]
//                    [--minutes M]
// codiff cache check DIR
// The training cache (pipeline/cache/frame_cache.h): `build` simulates training episodes once
// into DIR (episode i: scenario i mod n, seed S + i, as `codiff train` draws them live), keeping
// the episodes already there, and prints MB and seconds per frame; `check` prints the key in
// clear and the totals, and reads every record of every episode, naming any damaged one (exit 1).
// `codiff train ... --cache DIR` trains on it.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/cache/episode_file.h"
#include "pipeline/cache/frame_cache.h"
#include "sim/base/error.h"
#include "sim/base/progress.h"
#include "sim/scenario.h"
#include "tools/commands.h"
#include "tools/flags.h"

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
}

}  // namespace codiff::tools
