#pragma once
// The training cache: simulated episodes written once (SUMO -> LiDAR -> episode files) and read
// by `codiff train` in a shuffled order across episodes, instead of re-simulating each episode
// as it trains. Level 1 (this file) stores frames, not samples: every sample maker, noise draw
// and augmentation of training runs unchanged on the cached frames, so a sample made of a cached
// frame equals the one made live.
//
//   DIR/cache.json              the manifest: the key in clear, its digest, every episode
//   DIR/points/<name>-s<seed>-<digest>.ep   one episode file each (episode_file.h)
//
// The key holds what the frames depend on, by content: the cache format, each scenario's
// settings and the bytes of the files it names, the sensors, SUMO's version, the seeds and the
// scanning. A cache is reused only by a run of the same key (RequireSameKey, the one refusal
// path), grown by building it again with more episodes, and resumed after an interrupt (an
// episode is committed whole or not at all).
//
//   BuildSpec spec{scenarios, 1000, 8};
//   BuildPoints("build/cache/det", spec);
//   auto cache = FrameCache::Open("build/cache/det");
//   TrainingStream stream(ShuffledClips({cache}, seed, 0), ...);

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/frame_source.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

/// Bump when the layout changes or the simulator's output for the same inputs does (the LiDAR
/// model, the conversion from SUMO): caches of another format are refused, not read.
inline constexpr const char* kFrameCacheFormat = "codiff-frame-cache-1";

/// (field, value) pairs, in a fixed order; values are contents, not paths.
using CacheKey = std::vector<std::pair<std::string, std::string>>;

/// HashParts over every field and value.
std::string DigestOf(const CacheKey& key);

/// @throws codiff::Error naming `where` and every field whose value differs (both values), how
/// to build the cache anew, and nothing else if the keys are equal.
void RequireSameKey(const std::string& where, const CacheKey& stored, const CacheKey& wanted);

/// What a level-1 cache is made of.
struct BuildSpec {
  std::vector<sim::Scenario> scenarios;  ///< loaded and validated
  std::int64_t first_seed = 1000;
  std::int64_t episodes = 0;  ///< episode i: scenario i mod n, seed first_seed + i
  int episode_frames = 300;
  int scan_every = 5;
  int history_ticks = 0;  ///< ticks scanned before each scanned one (delayed senders)
  bool rotate_networks = false;
};

/// The key of a level-1 cache of `spec` (its episode count aside: growing is not a new cache).
CacheKey PointsKey(const BuildSpec& spec);

/// Episode i of training: scenario i mod n, seed first_seed + i, and with `rotate` the network
/// turned by a whole-degree angle drawn from the seed. `codiff train`'s live episodes are these.
struct TrainingEpisode {
  sim::Scenario scenario;
  std::int64_t seed = 0;
};
TrainingEpisode TrainingEpisodeOf(const std::vector<sim::Scenario>& scenarios,
                                  std::int64_t first_seed, bool rotate, std::int64_t i);

/// Makes an episode's frames (default: SimulatedFrames of it, with the spec's scanning).
using SourceMaker = std::function<std::unique_ptr<FrameSource>(const TrainingEpisode&)>;

struct BuildReport {
  int built = 0, kept = 0;
  std::int64_t records = 0, evaluated = 0, agent_frames = 0, bytes = 0;
  double seconds = 0.0;  ///< of the episodes built now
};

/// Builds episodes 0..spec.episodes-1 into `dir`, keeping those already there (a cache of
/// another key is refused). Each episode is written whole, then listed in the manifest, so an
/// interrupt loses only the episode in progress. With `stop_after_s` > 0 it stops at the first
/// episode boundary after that many seconds. @param note gets a line per episode built.
BuildReport BuildPoints(const std::string& dir, const BuildSpec& spec, const SourceMaker& make = {},
                        double stop_after_s = 0.0,
                        const std::function<void(const std::string&)>& note = {});

/// A level-1 cache opened for reading: its manifest, and every listed episode file's header and
/// trailer checked.
class FrameCache {
 public:
  struct Episode {
    std::string file;  ///< path
    std::string scenario;
    std::int64_t seed = 0;
    std::vector<std::int64_t> ticks;  ///< per record
    std::vector<bool> history_only;   ///< per record
    std::int64_t bytes = 0;
  };

  /// @throws codiff::Error naming the folder or file: no manifest, another format, a file
  /// missing, cut short or of another key.
  static std::shared_ptr<const FrameCache> Open(const std::string& dir);

  const std::string& dir() const { return dir_; }
  const CacheKey& key() const { return key_; }
  const std::string& digest() const { return digest_; }
  int history_ticks() const { return history_ticks_; }
  /// The classes of the actors in its frames, by name.
  const std::vector<std::string>& classes() const { return classes_; }
  const std::vector<Episode>& episodes() const { return episodes_; }
  /// Frames to train on (history-only records not counted), over all episodes.
  std::int64_t frames() const;
  std::int64_t bytes() const;
  /// "cache DIR (points <digest>, E episodes, N frames)": what a training run records.
  std::string Describe() const;

 private:
  std::string dir_;
  CacheKey key_;
  std::string digest_;
  int history_ticks_ = 0;
  std::vector<std::string> classes_;
  std::vector<Episode> episodes_;
};

/// Every record of every episode of `cache`, in order (history-only records marked so): a
/// cache read as one long source, for validation.
std::unique_ptr<FrameSource> AllFrames(std::shared_ptr<const FrameCache> cache);
/// The records of episode `episode` of `cache` (an index into episodes()), in order.
/// @throws codiff::Error naming the folder for an episode it does not have.
std::unique_ptr<FrameSource> EpisodeFrames(std::shared_ptr<const FrameCache> cache,
                                           std::size_t episode);

/// A permutation of 0..n-1 for `epoch`, drawn from `seed` (Fisher-Yates): the same for the same
/// arguments, another for another epoch.
std::vector<std::int64_t> EpochOrder(std::int64_t n, std::uint64_t seed, std::int64_t epoch);

/// TrainingStream's episodes from caches: the i-th "episode" is one frame to train on, the
/// (i mod N)-th of epoch i / N's order over all N frames of all caches, preceded by the records
/// of the `history` ticks before it in its own episode (marked history-only). Every frame comes
/// once per epoch, and the clip of i is a pure function of i, so a resumed run continues it.
/// @throws codiff::Error (when called) if the caches hold no frame.
std::function<std::unique_ptr<FrameSource>(std::int64_t)> ShuffledClips(
    std::vector<std::shared_ptr<const FrameCache>> caches, std::uint64_t seed, int history);

}  // namespace codiff::pipeline
