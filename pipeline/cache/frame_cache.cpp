#include "pipeline/cache/frame_cache.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "pipeline/cache/episode_file.h"
#include "pipeline/cache/manifest_json.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/progress.h"
#include "sim/base/random.h"
#include "sim/sumo_inputs.h"

namespace codiff::pipeline {

namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

// A scenario's part of the key: its settings as YAML with the paths it names replaced by their
// files' bytes, the frames set to the episode's, and what does not change the frames (its own
// seed, the channel, the evaluation) left at their defaults.
std::string ScenarioContent(sim::Scenario s, int episode_frames) {
  std::vector<std::string> parts;
  for (std::string* path : {&s.network.file, &s.network.plain.nodes, &s.network.plain.edges,
                            &s.network.plain.connections, &s.network.plain.tllogics}) {
    parts.push_back(path->empty() ? "" : ReadFileOrThrow(sim::ResolvePath(s, *path)));
    path->clear();
  }
  s.frames = episode_frames;
  s.random_seed = 0;
  s.channel = sim::ChannelConfig{};
  s.evaluation = sim::EvaluationConfig{};
  parts.push_back(config::YamlWriter::WriteStruct(s));
  return HashParts(parts);
}

std::string SensorsOf(const sim::Scenario& s) {
  return "vehicle " + s.lidar.vehicle.model + ", rsu " + s.lidar.rsu.model + " (lidar " +
         HashParts({config::YamlWriter::WriteStruct(s.lidar)}) + ")";
}

// Creates `dir`, or says in one line why it cannot be.
void MakeFolder(const std::string& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error || !fs::is_directory(dir)) {
    throw MakeError(dir, ": cannot be made a cache folder (",
                    error ? error.message() : "not a folder", ")");
  }
}

// Holds DIR/.lock while a build writes the folder: a second build is refused, not interleaved.
class FolderLock {
 public:
  explicit FolderLock(const std::string& dir) {
    MakeFolder(dir);
    const std::string path = dir + "/.lock";
    // Not inherited by the helper programs a build runs (netconvert, duarouter).
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) throw MakeError(path, ": cannot be created");
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      ::close(fd_);
      throw MakeError(dir, ": another `codiff cache build` is writing this cache; wait for it");
    }
  }
  ~FolderLock() { ::close(fd_); }
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

 private:
  int fd_ = -1;
};

// The manifest as a build keeps it: the key, and per episode index its file's entry.
struct Manifest {
  CacheKey key;
  int history_ticks = 0;
  std::vector<Json> episodes;  ///< by episode index; null where not built
};

Manifest ReadManifest(const std::string& dir) {
  const std::string path = dir + "/cache.json";
  const ManifestJson j(dir, path, kFrameCacheFormat, "frame cache");
  Manifest m;
  m.key = j.Key();
  j.Get([&m, &path](const ManifestJson& read) {
    m.history_ticks = read.Need("history_ticks").get<int>();
    for (const Json& e : read.Need("episodes")) {
      if (!e.is_null() && !(e.contains("file") && e["file"].is_string() && e.contains("bytes") &&
                            e["bytes"].is_number_unsigned())) {
        throw MakeError(path,
                        ": field 'episodes': expected entries with 'file' (a path) and "
                        "'bytes' (a size)");
      }
      m.episodes.push_back(e);
    }
    return 0;
  });
  return m;
}

void WriteManifest(const std::string& dir, const Manifest& m) {
  Json j;
  j["format"] = kFrameCacheFormat;
  j["digest"] = DigestOf(m.key);
  j["key"] = ManifestJson::KeyJson(m.key);
  j["history_ticks"] = m.history_ticks;
  j["episodes"] = m.episodes;
  WriteFileAtomically(dir + "/cache.json", j.dump(1) + "\n");
}

// Whether episode file `entry` is there, whole, of this key and of episode seed `seed`.
bool IsWhole(const std::string& dir, const Json& entry, const std::string& digest,
             std::int64_t seed) {
  const std::string path = dir + "/" + entry.at("file").get<std::string>();
  std::error_code error;
  if (fs::file_size(path, error) != entry.at("bytes").get<std::uint64_t>() || error) return false;
  try {
    const EpisodeReader reader(path);
    return reader.key_digest() == digest && reader.seed() == seed;
  } catch (const Error&) {
    return false;
  }
}

// Unlists every episode of `m` that is not whole, so that the manifest names only whole ones;
// those below `episodes` are built again.
void UnlistBroken(const std::string& dir, const std::string& digest, const BuildSpec& spec,
                  Manifest* m, const std::function<void(const std::string&)>& note) {
  for (std::size_t i = 0; i < m->episodes.size(); ++i) {
    Json& entry = m->episodes[i];
    const auto seed = spec.first_seed + static_cast<std::int64_t>(i);
    if (entry.is_null() || IsWhole(dir, entry, digest, seed)) continue;
    if (note) {
      note(dir + "/" + entry.at("file").get<std::string>() + ": damaged, cut short or missing; " +
           (static_cast<std::int64_t>(i) < spec.episodes ? "building it again" : "unlisted"));
    }
    entry = nullptr;
  }
}

// Simulates episode `ep` into `path`; returns its manifest entry.
Json BuildEpisode(const std::string& dir, const std::string& file, const TrainingEpisode& ep,
                  const BuildSpec& spec, const SourceMaker& make, const std::string& digest) {
  const auto start = std::chrono::steady_clock::now();
  std::unique_ptr<FrameSource> source =
      make ? make(ep)
           : std::make_unique<SimulatedFrames>(ep.scenario, ep.seed, spec.scan_every,
                                               spec.history_ticks);
  EpisodeWriter writer(dir + "/" + file, digest, ep.seed, ep.scenario.name);
  ProgressBar progress(ep.scenario.name + " s" + std::to_string(ep.seed), source->size());
  std::int64_t records = 0, evaluated = 0, agent_frames = 0, points = 0;
  std::set<std::string> classes;
  while (std::optional<CooperativeFrame> frame = source->Next()) {
    writer.Append(*frame);
    ++records;
    for (const sim::Actor& a : frame->actors) classes.insert(sim::ActorClassName(a.cls));
    if (!frame->history_only) {
      ++evaluated;
      agent_frames += static_cast<std::int64_t>(frame->agents.size());
      progress.Update(evaluated);
    }
    for (const AgentFrame& a : frame->agents) points += static_cast<std::int64_t>(a.cloud.size());
  }
  writer.Commit();
  progress.Finish();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return Json{{"file", file},
              {"scenario", ep.scenario.name},
              {"seed", ep.seed},
              {"records", records},
              {"evaluated", evaluated},
              {"agent_frames", agent_frames},
              {"points", points},
              {"bytes", writer.bytes()},
              {"seconds", std::round(seconds * 100) / 100},
              {"classes", std::vector<std::string>(classes.begin(), classes.end())}};
}

// Removes what a killed build left: temporary files in points/ that no episode lists.
void RemoveLeftovers(const std::string& dir) {
  std::error_code error;
  for (const fs::directory_entry& e : fs::directory_iterator(dir + "/points", error)) {
    if (e.path().extension() != ".ep") fs::remove(e.path(), error);
  }
}

}  // namespace

std::string DigestOf(const CacheKey& key) {
  std::vector<std::string> parts;
  for (const auto& [field, value] : key) parts.insert(parts.end(), {field, value});
  return HashParts(parts);
}

void RequireSameKey(const std::string& where, const CacheKey& stored, const CacheKey& wanted) {
  std::string differs;
  const auto value_in = [](const CacheKey& key, const std::string& field) -> std::string {
    for (const auto& [f, v] : key) {
      if (f == field) return v;
    }
    return "(none)";
  };
  std::vector<std::string> fields;
  for (const CacheKey* key : {&wanted, &stored}) {
    for (const auto& pair : *key) {
      if (std::find(fields.begin(), fields.end(), pair.first) == fields.end()) {
        fields.push_back(pair.first);
      }
    }
  }
  for (const std::string& field : fields) {
    const std::string a = value_in(stored, field), b = value_in(wanted, field);
    if (a == b) continue;
    differs += (differs.empty() ? "" : "; ") + field + " (cache: " + a + "; this run: " + b + ")";
  }
  if (differs.empty()) return;
  throw MakeError(where, ": a frame cache of other settings: ", differs,
                  ". Build this one with another --out folder, or remove ", where);
}

CacheKey PointsKey(const BuildSpec& spec) {
  using std::to_string;
  CacheKey key{{"format", kFrameCacheFormat}, {"sumo", sim::SumoVersion()}};
  for (std::size_t i = 0; i < spec.scenarios.size(); ++i) {
    const sim::Scenario& s = spec.scenarios[i];
    const std::string which = "scenario " + to_string(i) + " " + s.name;
    key.emplace_back(which, ScenarioContent(s, spec.episode_frames));
    key.emplace_back("sensor of " + which, SensorsOf(s));
  }
  key.insert(key.end(), {{"first_seed", to_string(spec.first_seed)},
                         {"episode_frames", to_string(spec.episode_frames)},
                         {"scan_every", to_string(spec.scan_every)},
                         {"history_ticks", to_string(spec.history_ticks)},
                         {"rotate_networks", spec.rotate_networks ? "on" : "off"}});
  return key;
}

TrainingEpisode TrainingEpisodeOf(const std::vector<sim::Scenario>& scenarios,
                                  std::int64_t first_seed, bool rotate, std::int64_t i) {
  if (scenarios.empty()) throw Error("training episodes: no scenario");
  TrainingEpisode ep{scenarios[static_cast<std::size_t>(i) % scenarios.size()], first_seed + i};
  if (rotate) {
    // The network turned by an angle of the episode's own, so roads run at every angle.
    Rng rng(static_cast<std::uint64_t>(ep.seed) ^ 0x726f74617465ULL);
    ep.scenario.network.rotation_deg = std::round(360.0 * rng.Uniform()) - 180.0;
  }
  return ep;
}

BuildReport BuildPoints(const std::string& dir, const BuildSpec& spec, const SourceMaker& make,
                        double stop_after_s, const std::function<void(const std::string&)>& note) {
  const CacheKey key = PointsKey(spec);
  const std::string digest = DigestOf(key);
  FolderLock lock(dir);
  Manifest m{key, spec.history_ticks, {}};
  if (fs::is_regular_file(dir + "/cache.json")) {
    const Manifest stored = ReadManifest(dir);
    RequireSameKey(dir, stored.key, key);
    m.episodes = stored.episodes;
  }
  MakeFolder(dir + "/points");
  RemoveLeftovers(dir);
  UnlistBroken(dir, digest, spec, &m, note);
  const auto start = std::chrono::steady_clock::now();
  BuildReport report;
  for (std::int64_t i = 0; i < spec.episodes; ++i) {
    if (m.episodes.size() <= static_cast<std::size_t>(i)) m.episodes.resize(i + 1);
    Json& entry = m.episodes[static_cast<std::size_t>(i)];
    if (!entry.is_null()) {
      ++report.kept;
      continue;
    }
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (stop_after_s > 0 && elapsed >= stop_after_s) break;
    const TrainingEpisode ep =
        TrainingEpisodeOf(spec.scenarios, spec.first_seed, spec.rotate_networks, i);
    const std::string file =
        "points/" + ep.scenario.name + "-s" + std::to_string(ep.seed) + "-" + digest + ".ep";
    entry = BuildEpisode(dir, file, ep, spec, make, digest);
    WriteManifest(dir, m);
    ++report.built;
    report.records += entry["records"].get<std::int64_t>();
    report.evaluated += entry["evaluated"].get<std::int64_t>();
    report.agent_frames += entry["agent_frames"].get<std::int64_t>();
    report.bytes += entry["bytes"].get<std::int64_t>();
    report.seconds += entry["seconds"].get<double>();
  }
  // Unbuilt slots are not listed: the manifest names only whole episodes.
  while (!m.episodes.empty() && m.episodes.back().is_null()) m.episodes.pop_back();
  WriteManifest(dir, m);
  return report;
}

std::shared_ptr<const FrameCache> FrameCache::Open(const std::string& dir) {
  if (!fs::is_regular_file(dir + "/cache.json")) {
    throw MakeError(dir, ": not a frame cache (no cache.json); build one with codiff cache build");
  }
  const Manifest m = ReadManifest(dir);
  auto cache = std::shared_ptr<FrameCache>(new FrameCache());
  cache->dir_ = dir;
  cache->key_ = m.key;
  cache->digest_ = DigestOf(m.key);
  cache->history_ticks_ = m.history_ticks;
  std::set<std::string> classes;
  for (const Json& entry : m.episodes) {
    if (entry.is_null()) continue;
    Episode e;
    e.file = dir + "/" + entry.at("file").get<std::string>();
    e.bytes = entry.at("bytes").get<std::int64_t>();
    std::error_code error;
    const auto size = fs::file_size(e.file, error);
    if (error) throw MakeError(e.file, ": listed in ", dir, "/cache.json but missing");
    if (size != static_cast<std::uintmax_t>(e.bytes)) {
      throw MakeError(e.file, ": cut short or changed (", size, " of ", e.bytes,
                      " bytes): codiff cache build with the settings codiff cache check ", dir,
                      " prints builds it again");
    }
    const EpisodeReader reader(e.file);
    if (reader.key_digest() != cache->digest_) {
      throw MakeError(e.file, ": of another cache (key ", reader.key_digest(), ", ", dir,
                      "/cache.json: ", cache->digest_, ")");
    }
    if (entry.contains("classes") && entry["classes"].is_array()) {
      for (const Json& c : entry["classes"]) {
        if (c.is_string()) classes.insert(c.get<std::string>());
      }
    }
    e.scenario = reader.scenario();
    e.seed = reader.seed();
    for (std::size_t r = 0; r < reader.records(); ++r) {
      e.ticks.push_back(reader.tick(r));
      e.history_only.push_back(reader.history_only(r));
    }
    cache->episodes_.push_back(std::move(e));
  }
  cache->classes_.assign(classes.begin(), classes.end());
  return cache;
}

std::int64_t FrameCache::frames() const {
  std::int64_t n = 0;
  for (const Episode& e : episodes_) {
    n += static_cast<std::int64_t>(std::count(e.history_only.begin(), e.history_only.end(), false));
  }
  return n;
}

std::int64_t FrameCache::bytes() const {
  std::int64_t n = 0;
  for (const Episode& e : episodes_) n += e.bytes;
  return n;
}

std::string FrameCache::Describe() const {
  return "cache " + dir_ + " (points " + digest_ + ", " + std::to_string(episodes_.size()) +
         " episodes, " + std::to_string(frames()) + " frames)";
}

std::vector<std::int64_t> EpochOrder(std::int64_t n, std::uint64_t seed, std::int64_t epoch) {
  std::vector<std::int64_t> order(static_cast<std::size_t>(n));
  for (std::int64_t i = 0; i < n; ++i) order[static_cast<std::size_t>(i)] = i;
  Rng rng(seed * 0x9E3779B97F4A7C15ULL + static_cast<std::uint64_t>(epoch));
  for (std::int64_t i = n - 1; i > 0; --i) {
    const auto j = static_cast<std::int64_t>(rng.Next() % static_cast<std::uint64_t>(i + 1));
    std::swap(order[static_cast<std::size_t>(i)], order[static_cast<std::size_t>(j)]);
  }
  return order;
}

namespace {

// One frame to train on and the records of the ticks before it in its episode.
class CachedClip : public FrameSource {
 public:
  CachedClip(const FrameCache::Episode& episode, std::size_t record, int history)
      : reader_(episode.file), describe_("cache episode " + episode.file) {
    const std::int64_t tick = episode.ticks[record];
    std::size_t first = record;
    while (first > 0 && episode.ticks[first - 1] >= tick - history) --first;
    for (std::size_t r = first; r <= record; ++r) records_.push_back(r);
  }
  std::optional<CooperativeFrame> Next() override {
    if (next_ == records_.size()) return std::nullopt;
    CooperativeFrame frame = reader_.Read(records_[next_]);
    // Only the clip's last frame is trained on; those before it are its past.
    frame.history_only = ++next_ < records_.size();
    return frame;
  }
  std::int64_t size() const override { return 1; }
  std::string Describe() const override { return describe_; }

 private:
  EpisodeReader reader_;
  std::string describe_;
  std::vector<std::size_t> records_;
  std::size_t next_ = 0;
};

// The records of the cache's episodes [first, last) one after the other.
class CacheInOrder : public FrameSource {
 public:
  CacheInOrder(std::shared_ptr<const FrameCache> cache, std::size_t first, std::size_t last)
      : cache_(std::move(cache)), episode_(first), last_(last) {
    for (std::size_t e = first; e < last; ++e) {
      const std::vector<bool>& history = cache_->episodes()[e].history_only;
      size_ += static_cast<std::int64_t>(std::count(history.begin(), history.end(), false));
    }
  }
  std::optional<CooperativeFrame> Next() override {
    const auto& episodes = cache_->episodes();
    while (episode_ < last_) {
      if (!reader_) reader_ = std::make_unique<EpisodeReader>(episodes[episode_].file);
      if (record_ < reader_->records()) return reader_->Read(record_++);
      reader_.reset();
      record_ = 0;
      ++episode_;
    }
    return std::nullopt;
  }
  std::int64_t size() const override { return size_; }
  std::string Describe() const override { return cache_->Describe(); }

 private:
  std::shared_ptr<const FrameCache> cache_;
  std::unique_ptr<EpisodeReader> reader_;
  std::size_t episode_ = 0, last_ = 0, record_ = 0;
  std::int64_t size_ = 0;
};

}  // namespace

std::unique_ptr<FrameSource> AllFrames(std::shared_ptr<const FrameCache> cache) {
  const std::size_t n = cache->episodes().size();
  return std::make_unique<CacheInOrder>(std::move(cache), 0, n);
}

std::unique_ptr<FrameSource> EpisodeFrames(std::shared_ptr<const FrameCache> cache,
                                           std::size_t episode) {
  if (episode >= cache->episodes().size()) {
    throw MakeError(cache->dir(), ": no episode ", episode, " (it has ", cache->episodes().size(),
                    ")");
  }
  return std::make_unique<CacheInOrder>(std::move(cache), episode, episode + 1);
}

std::function<std::unique_ptr<FrameSource>(std::int64_t)> ShuffledClips(
    std::vector<std::shared_ptr<const FrameCache>> caches, std::uint64_t seed, int history) {
  // Every frame to train on, as (episode, record), episode-major over the caches.
  struct Frame {
    const FrameCache::Episode* episode;
    std::size_t record;
  };
  auto frames = std::make_shared<std::vector<Frame>>();
  for (const auto& cache : caches) {
    for (const FrameCache::Episode& e : cache->episodes()) {
      for (std::size_t r = 0; r < e.ticks.size(); ++r) {
        if (!e.history_only[r]) frames->push_back({&e, r});
      }
    }
  }
  auto order = std::make_shared<std::vector<std::int64_t>>();
  auto epoch = std::make_shared<std::int64_t>(-1);
  // `frames` points into the caches' episodes: the lambda holds the caches for as long as it
  // lives. Called from one thread (TrainingStream's).
  return [caches, frames, order, epoch, seed,
          history](std::int64_t i) -> std::unique_ptr<FrameSource> {
    const auto n = static_cast<std::int64_t>(frames->size());
    if (n == 0) throw Error("frame caches: no frame to train on (build more episodes)");
    if (*epoch != i / n) {
      *epoch = i / n;
      *order = EpochOrder(n, seed, *epoch);
    }
    const Frame& f = (*frames)[static_cast<std::size_t>((*order)[static_cast<std::size_t>(i % n)])];
    return std::make_unique<CachedClip>(*f.episode, f.record, history);
  };
}

}  // namespace codiff::pipeline
