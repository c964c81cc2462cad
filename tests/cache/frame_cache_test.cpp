// The training cache: episode files hold frames bit for bit (checked against the documented
// layout by a parser of the test's own), a cached simulation equals the live one, a cache of
// other settings is refused naming the setting, an interrupted or damaged build resumes by
// rebuilding only what is broken, and the shuffled reader gives every frame once per epoch with
// the past of its own episode.
#include "pipeline/cache/frame_cache.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>

#include "pipeline/cache/episode_file.h"
#include "pipeline/cooperative/fusion.h"
#include "pipeline/detector/detector.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/random.h"
#include "tests/cache/made_up_frames.h"
#include "tests/error_text.h"

namespace codiff::pipeline {
namespace {

namespace fs = std::filesystem;

std::string Scratch(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/codiff_cache_test_" +
                          std::to_string(Fnv1a(CODIFF_BINARY_DIR) % 1000000007ULL) + "/" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

template <typename T>
bool SameBits(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

bool SamePose(const sim::PlanarPose& a, const sim::PlanarPose& b) {
  return a.position == b.position && SameBits(a.yaw, b.yaw);
}

// Everything a frame holds but the points' rings and times (which the cache does not store).
void ExpectSameFrame(const CooperativeFrame& a, const CooperativeFrame& b) {
  EXPECT_EQ(a.tick, b.tick);
  EXPECT_TRUE(SameBits(a.time, b.time));
  EXPECT_EQ(a.history_only, b.history_only);
  ASSERT_EQ(a.actors.size(), b.actors.size());
  for (std::size_t i = 0; i < a.actors.size(); ++i) {
    const sim::Actor &x = a.actors[i], &y = b.actors[i];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.uid, y.uid);
    EXPECT_EQ(x.cls, y.cls);
    EXPECT_TRUE(x.center == y.center && x.size == y.size && x.velocity == y.velocity);
    EXPECT_TRUE(SameBits(x.yaw, y.yaw) && SameBits(x.speed, y.speed));
  }
  ASSERT_EQ(a.agents.size(), b.agents.size());
  for (std::size_t i = 0; i < a.agents.size(); ++i) {
    const AgentFrame &x = a.agents[i], &y = b.agents[i];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.kind, y.kind);
    EXPECT_EQ(x.actor_uid, y.actor_uid);
    EXPECT_TRUE(SamePose(x.lidar, y.lidar) && SamePose(x.vehicle, y.vehicle));
    EXPECT_TRUE(SameBits(x.speed, y.speed));
    EXPECT_EQ(x.cloud.sensor, y.cloud.sensor);
    EXPECT_EQ(x.cloud.rings, y.cloud.rings);
    EXPECT_EQ(x.cloud.columns, y.cloud.columns);
    EXPECT_TRUE(SameBits(x.cloud.stamp, y.cloud.stamp) && SamePose(x.cloud.pose, y.cloud.pose));
    EXPECT_TRUE(SameBits(x.cloud.x, y.cloud.x) && SameBits(x.cloud.y, y.cloud.y) &&
                SameBits(x.cloud.z, y.cloud.z) && SameBits(x.cloud.intensity, y.cloud.intensity) &&
                SameBits(x.cloud.label, y.cloud.label))
        << "agent " << x.id << " at tick " << a.tick;
  }
}

// What `f` throws, or "(no error)".
std::string ErrorOf(const std::function<void()>& f) { return ErrorText(f, "(no error)"); }

TEST(EpisodeFile, HoldsEveryFieldBitForBit) {
  const std::string path = Scratch("roundtrip") + "/e.ep";
  std::vector<CooperativeFrame> frames;
  for (int t = 0; t < 3; ++t) frames.push_back(MadeUpFrame(10 + t, t == 1, 7 + t));
  frames[0].actors.clear();  // the first record's layout, for the parser below
  {
    EpisodeWriter writer(path, "digest16", 1234, "made_up");
    for (const CooperativeFrame& f : frames) writer.Append(f);
    writer.Commit();
  }
  EpisodeReader reader(path);
  EXPECT_EQ(reader.key_digest(), "digest16");
  EXPECT_EQ(reader.seed(), 1234);
  EXPECT_EQ(reader.scenario(), "made_up");
  ASSERT_EQ(reader.records(), 3u);
  EXPECT_TRUE(reader.history_only(1));
  for (std::size_t r = 0; r < 3; ++r) {
    EXPECT_EQ(reader.tick(r), frames[r].tick);
    ExpectSameFrame(reader.Read(r), frames[r]);
  }
  const lidar::PointCloud read = reader.Read(2).agents[0].cloud;     // rings, times not stored:
  EXPECT_EQ(read.ring, std::vector<std::uint16_t>(read.size(), 0));  // zeros
  EXPECT_EQ(read.time, std::vector<float>(read.size(), 0.0f));

  // The first agent's x[] where episode_file.h's layout puts it, read without EpisodeReader.
  const std::string bytes = ReadFileOrThrow(path);
  const std::size_t header = 8 + 4 + (4 + 8) + 8 + (4 + 7);
  const std::size_t agent0 = header + 8 + (8 + 8 + 1 + 4) + 4;  // record length, frame, agents
  const std::size_t cloud = agent0 + 4 + 1 + 4 + 32 + 32 + 8;
  const std::size_t n_at = cloud + (4 + 5) + 4 + 4 + 8 + 32;
  std::uint64_t n = 0;
  std::memcpy(&n, bytes.data() + n_at, 8);
  ASSERT_EQ(n, frames[0].agents[0].cloud.size());
  std::vector<float> x(n);
  std::memcpy(x.data(), bytes.data() + n_at + 8, n * 4);
  EXPECT_TRUE(SameBits(x, frames[0].agents[0].cloud.x));
  EXPECT_EQ(std::string(bytes.data() + bytes.size() - 8, 7), "CDFCEND");
}

TEST(EpisodeFile, ACutShortOrDamagedFileIsNamedNotRead) {
  const std::string dir = Scratch("damaged");
  {
    EpisodeWriter writer(dir + "/e.ep", "d", 1, "s");
    writer.Append(MadeUpFrame(3, false, 1));
    writer.Commit();
    EpisodeWriter abandoned(dir + "/never.ep", "d", 1, "s");
    abandoned.Append(MadeUpFrame(3, false, 1));  // destroyed without Commit
  }
  EXPECT_FALSE(fs::exists(dir + "/never.ep"));
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator{}), 1);
  std::string bytes = ReadFileOrThrow(dir + "/e.ep");
  bytes[200] = static_cast<char>(bytes[200] ^ 1);  // inside record 0 (an actor's bytes)
  WriteFileAtomically(dir + "/flipped.ep", bytes);
  EpisodeReader flipped(dir + "/flipped.ep");
  const std::string checksum = ErrorOf([&] { flipped.Read(0); });
  EXPECT_NE(checksum.find("flipped.ep: record 0 (tick 3): is damaged (checksum)"),
            std::string::npos)
      << checksum;
  bytes = ReadFileOrThrow(dir + "/e.ep");
  const std::size_t header = 8 + 4 + (4 + 1) + 8 + (4 + 1);
  bytes[header + 7] = static_cast<char>(0x7f);  // record 0's length, not under its checksum
  WriteFileAtomically(dir + "/long.ep", bytes);
  EpisodeReader long_record(dir + "/long.ep");
  const std::string length = ErrorOf([&] { long_record.Read(0); });
  EXPECT_NE(length.find("long.ep: record 0 (tick 3): is damaged (its length)"), std::string::npos)
      << length;
  fs::resize_file(dir + "/e.ep", fs::file_size(dir + "/e.ep") - 100);
  const std::string cut = ErrorOf([&] { EpisodeReader reader(dir + "/e.ep"); });
  EXPECT_NE(cut.find("e.ep: cut short"), std::string::npos) << cut;
}

BuildSpec SpecOf(int episodes) {
  BuildSpec spec;
  spec.scenarios = {
      sim::LoadScenario(std::string(CODIFF_SOURCE_DIR) + "/scenarios/intersection.yaml")};
  spec.first_seed = 50;
  spec.episodes = episodes;
  spec.episode_frames = 11;
  spec.history_ticks = 1;
  return spec;
}

TEST(FrameCache, ACacheOfOtherSettingsIsRefusedNamingThem) {
  const std::string dir = Scratch("key");
  MadeUpEpisodes made;
  BuildPoints(dir, SpecOf(1), made.maker());
  BuildSpec other = SpecOf(1);
  other.scan_every = 2;
  other.scenarios[0].lidar.vehicle = sim::SensorConfig::Of("vlp16");
  const std::string error = ErrorOf([&] { BuildPoints(dir, other, made.maker()); });
  EXPECT_NE(error.find(dir + ": a frame cache of other settings"), std::string::npos) << error;
  EXPECT_NE(error.find("scan_every (cache: 5; this run: 2)"), std::string::npos) << error;
  EXPECT_NE(error.find("sensor of scenario 0 intersection (cache: vehicle hdl64, rsu vls128"),
            std::string::npos)
      << error;
  EXPECT_NE(error.find("this run: vehicle vlp16"), std::string::npos) << error;
  EXPECT_EQ(made.made(50), 1);
  // The same content elsewhere is the same cache; the channel does not change the frames.
  const std::string elsewhere = Scratch("key_copy");
  const std::string scenarios = std::string(CODIFF_SOURCE_DIR) + "/scenarios";
  fs::create_directories(elsewhere + "/networks");
  for (const char* file :
       {"intersection.yaml", "networks/intersection.nod.xml", "networks/intersection.edg.xml"}) {
    fs::copy_file(scenarios + "/" + file, elsewhere + "/" + file);
  }
  BuildSpec same = SpecOf(1);
  same.scenarios[0] = sim::LoadScenario(elsewhere + "/intersection.yaml");
  same.scenarios[0].channel.sigma_t = 0.4;
  EXPECT_EQ(DigestOf(PointsKey(same)), DigestOf(PointsKey(SpecOf(1))));
  // A network file of other content is another cache.
  std::ofstream(elsewhere + "/networks/intersection.edg.xml", std::ios::app) << "<!-- -->\n";
  EXPECT_NE(DigestOf(PointsKey(same)), DigestOf(PointsKey(SpecOf(1))));
  // Another format is refused before anything is read.
  std::string manifest = ReadFileOrThrow(dir + "/cache.json");
  manifest.replace(manifest.find(kFrameCacheFormat), std::strlen(kFrameCacheFormat),
                   "codiff-frame-cache-0");
  WriteFileAtomically(dir + "/cache.json", manifest);
  EXPECT_NE(
      ErrorOf([&] { FrameCache::Open(dir); }).find("frame cache format \"codiff-frame-cache-0\""),
      std::string::npos);
}

TEST(FrameCache, AResumedBuildRebuildsOnlyWhatIsMissingOrCutShort) {
  const std::string dir = Scratch("resume");
  MadeUpEpisodes made;
  BuildReport first = BuildPoints(dir, SpecOf(3), made.maker());
  EXPECT_EQ(first.built, 3);
  EXPECT_EQ(first.evaluated, 9);
  EXPECT_EQ(first.records, 15);
  auto cache = FrameCache::Open(dir);
  ASSERT_EQ(cache->episodes().size(), 3u);
  EXPECT_EQ(cache->frames(), 9);
  const std::string ep1 = cache->episodes()[1].file;
  EXPECT_EQ(cache->episodes()[1].seed, 51);
  const std::string before = ReadFileOrThrow(ep1);
  fs::resize_file(ep1, before.size() - 100);
  WriteFileAtomically(dir + "/points/x.ep.tmp.999", "left by a killed build");
  const std::string error = ErrorOf([&] { FrameCache::Open(dir); });
  EXPECT_NE(error.find(ep1 + ": cut short or changed"), std::string::npos) << error;

  BuildReport again = BuildPoints(dir, SpecOf(4), made.maker());  // grown by one, too
  EXPECT_EQ(again.kept, 2);
  EXPECT_EQ(again.built, 2);
  EXPECT_EQ(made.made(50), 1);
  EXPECT_EQ(made.made(51), 2);
  EXPECT_EQ(made.made(53), 1);
  EXPECT_EQ(ReadFileOrThrow(ep1), before);
  EXPECT_FALSE(fs::exists(dir + "/points/x.ep.tmp.999"));
  EXPECT_EQ(FrameCache::Open(dir)->episodes().size(), 4u);

  // A listed file gone, beyond the episodes asked for now: unlisted, said, the rest kept.
  const std::string ep3 = FrameCache::Open(dir)->episodes()[3].file;
  fs::remove(ep3);
  std::vector<std::string> notes;
  const BuildReport shrunk = BuildPoints(dir, SpecOf(2), made.maker(), 0.0,
                                         [&](const std::string& line) { notes.push_back(line); });
  EXPECT_EQ(shrunk.kept, 2);
  EXPECT_EQ(shrunk.built, 0);
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_EQ(notes[0], ep3 + ": damaged, cut short or missing; unlisted");
  EXPECT_EQ(FrameCache::Open(dir)->episodes().size(), 3u);
}

TEST(FrameCache, ShuffledClipsGiveEveryFrameOncePerEpochWithItsOwnPast) {
  const std::vector<std::int64_t> order = EpochOrder(50, 9, 0);
  EXPECT_EQ(std::set<std::int64_t>(order.begin(), order.end()).size(), 50u);
  EXPECT_EQ(EpochOrder(50, 9, 0), order);
  EXPECT_NE(EpochOrder(50, 9, 1), order);
  EXPECT_NE(EpochOrder(50, 10, 0), order);

  const std::string dir = Scratch("shuffle");
  MadeUpEpisodes made;
  BuildPoints(dir, SpecOf(3), made.maker());
  const auto clips = ShuffledClips({FrameCache::Open(dir)}, 3, 1);
  std::multiset<std::pair<double, std::int64_t>> seen;  // (first actor's x, tick)
  std::vector<std::int64_t> ticks_of_first_epoch;
  for (std::int64_t i = 0; i < 9; ++i) {
    std::unique_ptr<FrameSource> clip = clips(i);
    std::vector<CooperativeFrame> frames;
    while (auto f = clip->Next()) frames.push_back(*f);
    ASSERT_FALSE(frames.empty());
    const CooperativeFrame& last = frames.back();
    EXPECT_FALSE(last.history_only);
    ticks_of_first_epoch.push_back(last.tick);
    seen.insert({last.actors[0].center.x(), last.tick});
    // The past: tick t - 1 of the same episode (none before tick 0), marked history.
    ASSERT_EQ(frames.size(), last.tick == 0 ? 1u : 2u) << "tick " << last.tick;
    if (frames.size() == 2) {
      EXPECT_TRUE(frames[0].history_only);
      EXPECT_EQ(frames[0].tick, last.tick - 1);
      EXPECT_EQ(frames[0].agents[0].cloud.stamp, 0.1 * static_cast<double>(last.tick - 1) + 1e-13);
    }
  }
  const std::set<std::pair<double, std::int64_t>> distinct(seen.begin(), seen.end());
  EXPECT_EQ(distinct.size(), 9u);
  // The second epoch: the same frames in another order.
  std::vector<std::int64_t> second;
  for (std::int64_t i = 9; i < 18; ++i) {
    auto clip = clips(i);
    std::optional<CooperativeFrame> f, last;
    while ((f = clip->Next())) last = f;
    second.push_back(last->tick);
  }
  EXPECT_EQ(std::multiset<std::int64_t>(second.begin(), second.end()),
            std::multiset<std::int64_t>(ticks_of_first_epoch.begin(), ticks_of_first_epoch.end()));
}

// One episode read on its own gives the records that reading the whole cache gives for it.
TEST(FrameCache, AnEpisodeReadAloneIsItsPartOfTheWholeCache) {
  const std::string dir = Scratch("episode_frames");
  MadeUpEpisodes made;
  BuildPoints(dir, SpecOf(3), made.maker());
  const auto cache = FrameCache::Open(dir);
  std::vector<std::pair<double, std::int64_t>> all, alone;  // (first actor's x, tick)
  std::unique_ptr<FrameSource> whole = AllFrames(cache);
  while (auto f = whole->Next()) all.push_back({f->actors[0].center.x(), f->tick});
  std::unique_ptr<FrameSource> second = EpisodeFrames(cache, 1);
  while (auto f = second->Next()) alone.push_back({f->actors[0].center.x(), f->tick});
  const std::size_t records = cache->episodes()[0].ticks.size();
  ASSERT_EQ(alone.size(), cache->episodes()[1].ticks.size());
  ASSERT_GE(all.size(), records + alone.size());
  EXPECT_TRUE(std::equal(alone.begin(), alone.end(), all.begin() + static_cast<long>(records)));
  const std::vector<bool>& history = cache->episodes()[1].history_only;
  EXPECT_EQ(second->size(), std::count(history.begin(), history.end(), false));
  EXPECT_EQ(ErrorOf([&] { EpisodeFrames(cache, 3); }), dir + ": no episode 3 (it has 3)");
}

// A cached simulation equals the live one, and so do the training samples made of it.
TEST(FrameCache, CachedSimulationEqualsTheLiveOneSampleForSample) {
  const std::string dir = Scratch("live");
  BuildSpec spec;
  spec.scenarios = {
      sim::LoadScenario(std::string(CODIFF_SOURCE_DIR) + "/scenarios/intersection.yaml")};
  spec.first_seed = 70;
  spec.episodes = 1;
  spec.episode_frames = 5;
  spec.scan_every = 2;
  spec.history_ticks = 1;
  spec.scenarios[0].frames = spec.episode_frames;
  BuildPoints(dir, spec);
  const TrainingEpisode ep = TrainingEpisodeOf(spec.scenarios, spec.first_seed, false, 0);
  SimulatedFrames live(ep.scenario, ep.seed, spec.scan_every, spec.history_ticks);
  EpisodeReader cached(FrameCache::Open(dir)->episodes()[0].file);
  const DetectorConfig config;
  CooperativeSampling sampling;
  sampling.max_delay_frames = 1;
  std::size_t r = 0;
  std::optional<CooperativeFrame> previous, previous_cached;
  while (std::optional<CooperativeFrame> frame = live.Next()) {
    ASSERT_LT(r, cached.records());
    const CooperativeFrame from_cache = cached.Read(r++);
    ExpectSameFrame(from_cache, *frame);
    if (frame->history_only) {
      previous = frame;
      previous_cached = from_cache;
      continue;
    }
    const std::vector<const CooperativeFrame*> past{previous ? &*previous : nullptr};
    const std::vector<const CooperativeFrame*> past_cached{previous_cached ? &*previous_cached
                                                                           : nullptr};
    for (std::size_t a = 0; a < frame->agents.size(); ++a) {
      const DetectorSample x = MakeTrainingSample(*frame, a, config);
      const DetectorSample y = MakeTrainingSample(from_cache, a, config);
      EXPECT_TRUE(SameBits(x.x, y.x) && SameBits(x.intensity, y.intensity));
      EXPECT_EQ(x.boxes.size(), y.boxes.size());
      const DetectorSample c = CooperativeTrainingSample(*frame, a, config, sampling, 5 + a, past);
      const DetectorSample d =
          CooperativeTrainingSample(from_cache, a, config, sampling, 5 + a, past_cached);
      ASSERT_EQ(c.senders.size(), d.senders.size());
      for (std::size_t s = 0; s < c.senders.size(); ++s) {
        EXPECT_TRUE(SameBits(c.senders[s].x, d.senders[s].x));
        EXPECT_TRUE(SameBits(c.senders[s].x_m, d.senders[s].x_m));
        EXPECT_EQ(c.senders[s].delay_s, d.senders[s].delay_s);
      }
    }
    previous.reset();
    previous_cached.reset();
  }
  EXPECT_EQ(r, cached.records());
  EXPECT_EQ(r, 5u);  // evaluated 0, 2, 4 and history 1, 3
}

}  // namespace
}  // namespace codiff::pipeline
