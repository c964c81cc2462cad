#include "pipeline/tcm/latent_level.h"

#include <torch/torch.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "pipeline/cache/manifest_json.h"
#include "pipeline/detector/network.h"
#include "pipeline/fusion/feature_fusion.h"
#include "pipeline/tcm/latent_records.h"
#include "sim/base/config_io.h"
#include "sim/base/error.h"
#include "sim/base/files.h"
#include "sim/base/random.h"

namespace codiff::pipeline::tcm {

namespace fs = std::filesystem;
using Json = ManifestJson::Json;

namespace {

const char* const kManifest = "/latents.json";

std::string TensorBytes(const torch::Tensor& t) {
  const torch::Tensor c = t.contiguous().cpu();
  return std::string(static_cast<const char*>(c.data_ptr()), c.numel() * c.element_size());
}

std::string ShardName(std::int64_t shard) {
  char name[32];
  std::snprintf(name, sizeof(name), "shard-%05lld.pt", static_cast<long long>(shard));
  return name;
}

struct Manifest {
  CacheKey key;
  int latent = 0, slots = 0;
  std::vector<Json> shards;  ///< {file, records, bytes, digest}
};

Manifest ReadManifest(const std::string& dir) {
  const std::string path = dir + kManifest;
  const ManifestJson j(dir, path, kLatentLevelFormat, "latent level");
  Manifest m;
  m.key = j.Key();
  j.Get([&m, &path](const ManifestJson& read) {
    m.latent = read.Need("latent").get<int>();
    m.slots = read.Need("slots").get<int>();
    for (const Json& s : read.Need("shards")) {
      if (!(s.contains("file") && s["file"].is_string() && s.contains("records") &&
            s.contains("bytes") && s.contains("digest"))) {
        throw MakeError(path,
                        ": field 'shards': expected entries with file, records, bytes and "
                        "digest");
      }
      m.shards.push_back(s);
    }
    return 0;
  });
  return m;
}

void WriteManifest(const std::string& dir, const Manifest& m) {
  Json j;
  j["format"] = kLatentLevelFormat;
  j["digest"] = DigestOf(m.key);
  j["key"] = ManifestJson::KeyJson(m.key);
  j["latent"] = m.latent;
  j["slots"] = m.slots;
  j["shards"] = m.shards;
  WriteFileAtomically(dir + kManifest, j.dump(1) + "\n");
}

// The shard's records, its bytes checked against the manifest's digest first.
std::vector<torch::Tensor> ReadShard(const std::string& dir, const Json& entry) {
  const std::string path = dir + "/" + entry["file"].get<std::string>();
  if (!fs::is_regular_file(path)) {
    throw MakeError(path, ": shard listed in ", dir, kManifest,
                    " is missing (build the level again: codiff cache latents)");
  }
  const std::string bytes = ReadFileOrThrow(path);
  if (bytes.size() != entry["bytes"].get<std::size_t>() ||
      Fnv1aHex(bytes) != entry["digest"].get<std::string>()) {
    throw MakeError(path, ": damaged shard (", bytes.size(), " bytes, digest ", Fnv1aHex(bytes),
                    "; the manifest lists ", entry["bytes"].get<std::size_t>(), " bytes, ",
                    entry["digest"].get<std::string>(),
                    "): remove it and build the level again (codiff cache latents)");
  }
  std::vector<torch::Tensor> records;
  std::istringstream in(bytes);
  torch::load(records, in);
  if (static_cast<std::int64_t>(records.size()) != entry["records"].get<std::int64_t>()) {
    throw MakeError(path, ": ", records.size(), " records, the manifest lists ",
                    entry["records"].get<std::int64_t>());
  }
  return records;
}

// The cooperative sample of record i: clip i of the caches' shuffled frames, one of its agents
// as the ego, with noise and delays of the record's own seed.
DetectorSample RecordSample(const Detector& detector, const LatentSpec& spec,
                            const std::function<std::unique_ptr<FrameSource>(std::int64_t)>& clips,
                            std::int64_t i) {
  std::unique_ptr<FrameSource> clip = clips(i);
  std::vector<CooperativeFrame> frames;
  while (auto f = clip->Next()) frames.push_back(std::move(*f));
  const CooperativeFrame& frame = frames.back();
  // past[k - 1]: the frame of tick t - k.
  std::vector<const CooperativeFrame*> past(
      static_cast<std::size_t>(spec.sampling.max_delay_frames), nullptr);
  for (const CooperativeFrame& f : frames) {
    const std::int64_t k = frame.tick - f.tick;
    if (k >= 1 && k <= static_cast<std::int64_t>(past.size())) {
      past[static_cast<std::size_t>(k - 1)] = &f;
    }
  }
  const std::uint64_t seed = spec.seed * 0x9E3779B97F4A7C15ULL + static_cast<std::uint64_t>(i);
  Rng rng(seed);
  const auto ego =
      static_cast<std::size_t>(rng.Uniform() * static_cast<double>(frame.agents.size())) %
      frame.agents.size();
  CooperativeSampling sampling = spec.sampling;
  sampling.truth = true;
  return CooperativeTrainingSample(frame, ego, detector.config(), sampling, seed + 1, past);
}

// The caches' shuffled clips, with the history the caches hold.
std::function<std::unique_ptr<FrameSource>(std::int64_t)> ClipsOf(const LatentSpec& spec) {
  std::vector<std::shared_ptr<const FrameCache>> caches;
  int history = 0;
  for (const std::string& c : spec.caches) {
    caches.push_back(FrameCache::Open(c));
    history = std::max(history, caches.back()->history_ticks());
  }
  return ShuffledClips(caches, spec.seed, history);
}

}  // namespace

DetectorSample RecordSampleOf(const Detector& detector, const LatentSpec& spec, std::int64_t i) {
  return RecordSample(detector, spec, ClipsOf(spec), i);
}

PlacedAgents PlaceForTcm(const Detector& detector, const torch::Tensor& own,
                         const DetectorSample& sample, bool truth) {
  const fusion::LevelAgents agents =
      fusion::SampleAgents(detector, {own}, sample, /*scales=*/false, truth);
  PlacedAgents out;
  out.agents = agents.levels()[0];
  out.base = fusion::TcmBase(out.agents, fusion::LayersOf(detector).tcm->config());
  return out;
}

int RecordChannels(int latent, int slots) {
  return 2 * latent + slots * (latent + 1 + kMetaPlanes);
}

LatentRecord LatentRecordOf(Detector* detector, const DetectorSample& sample) {
  TcmLayers tcm = fusion::LayersOf(*detector).tcm;
  if (!tcm) throw MakeError("latent record: the weights have no TCM layers");
  if (!sample.senders.empty() && sample.senders[0].truth.x.empty()) {
    throw MakeError("latent record: a sample without truth sweeps (CooperativeSampling::truth)");
  }
  torch::NoGradGuard no_grad;
  net::PointPillarsNetImpl& net = net::Network(*detector);
  net.eval();
  std::vector<DetectorSample> batch{sample};
  const net::TrainingBatch prepared =
      net::PrepareBatch(detector->config(), TrainConfig{}, 0, &batch, /*augment=*/false);
  const torch::Tensor own = net.Neck(net.Encode(prepared.input))[0];
  const PlacedAgents observed = PlaceForTcm(*detector, own, batch[0], false);
  const PlacedAgents truth = PlaceForTcm(*detector, own, batch[0], true);
  std::vector<torch::Tensor> maps, masks;
  for (const fusion::AgentMap& a : observed.agents) {
    maps.push_back(a.features), masks.push_back(a.mask);
  }
  LatentRecord record;
  record.z_base = tcm->codec()->Encode(observed.base.unsqueeze(0))[0];
  record.z_truth = tcm->codec()->Encode(truth.base.unsqueeze(0))[0];
  const AgentMeta meta = fusion::MetaOf(observed.agents);
  record.condition = tcm->MakeCondition(maps, masks, {}, &meta);
  if (!record.condition.extras.defined()) {
    // Weights whose condition reads no meta planes: the level stores them all the same.
    const torch::Tensor stacked = torch::stack(masks);
    const std::int64_t slots = record.condition.masks.size(1);
    const std::int64_t n = std::min<std::int64_t>(stacked.size(0), slots);
    torch::Tensor extras = torch::zeros({1, slots, kMetaPlanes, stacked.size(2), stacked.size(3)});
    extras[0].slice(0, 0, n).copy_(MetaPlanes(meta, stacked).slice(0, 0, n) *
                                   stacked.slice(0, 0, n));
    record.condition.extras = extras;
  }
  return record;
}

torch::Tensor JoinRecord(const LatentRecord& r) {
  const ConditionSlots& c = r.condition;
  return torch::cat({r.z_base, r.z_truth, c.latents[0].flatten(0, 1), c.masks[0].flatten(0, 1),
                     c.extras[0].flatten(0, 1)})
      .to(torch::kFloat16)
      .contiguous();
}

LatentRecord SplitRecord(const torch::Tensor& stored, int latent, int slots) {
  if (stored.dim() != 3 || stored.size(0) != RecordChannels(latent, slots)) {
    throw MakeError("latent record of shape ", stored.sizes(), ", expected [",
                    RecordChannels(latent, slots), ", H, W]");
  }
  const torch::Tensor x = stored.to(torch::kFloat32);
  const std::int64_t h = x.size(1), w = x.size(2), c = latent, s = slots;
  LatentRecord r;
  r.z_base = x.slice(0, 0, c);
  r.z_truth = x.slice(0, c, 2 * c);
  std::int64_t at = 2 * c;
  r.condition.latents = x.slice(0, at, at + s * c).view({1, s, c, h, w});
  at += s * c;
  r.condition.masks = x.slice(0, at, at + s).view({1, s, 1, h, w});
  at += s;
  r.condition.extras = x.slice(0, at, at + s * kMetaPlanes).view({1, s, kMetaPlanes, h, w});
  return r;
}

std::string FrozenPartsDigest(const Detector& detector) {
  std::vector<std::string> parts;
  const net::PointPillarsNetImpl& net = net::Network(detector);
  auto add = [&parts](const auto& items) {
    for (const auto& item : items) {
      if (item.key().rfind("tcm.denoiser.", 0) == 0) continue;
      parts.push_back(item.key());
      parts.push_back(TensorBytes(item.value()));
    }
  };
  add(net.named_parameters());
  add(net.named_buffers());
  return HashParts(parts);
}

namespace {

// The key's fields the weights determine.
CacheKey WeightFields(const Detector& detector) {
  const TcmLayers tcm = fusion::LayersOf(detector).tcm;
  if (!tcm) throw MakeError("latent level: the weights have no TCM layers");
  const TcmConfig& t = tcm->config();
  return {{"frozen weights (encoder, base fusion, codec)", FrozenPartsDigest(detector)},
          {"tau", std::to_string(t.compression_rate)},
          {"slots", std::to_string(t.slots)},
          {"base", t.base}};
}

}  // namespace

CacheKey LatentKey(const Detector& detector, const LatentSpec& spec) {
  CacheKey key{{"format", kLatentLevelFormat}};
  for (const std::string& dir : spec.caches) {
    key.emplace_back("frame cache", FrameCache::Open(dir)->digest());
  }
  const CacheKey weights = WeightFields(detector);
  key.insert(key.end(), weights.begin(), weights.end());
  const CooperativeSampling& s = spec.sampling;
  key.insert(key.end(), {{"senders", std::to_string(s.max_senders)},
                         {"sender range", config::FormatDouble(s.range)},
                         {"sigma", config::FormatDouble(s.sigma_min) + ".." +
                                       config::FormatDouble(s.sigma_max)},
                         {"delay frames", std::to_string(s.max_delay_frames)},
                         {"feature frame", config::NameOf(s.feature_frame)},
                         {"calibrated share", config::FormatDouble(s.calibrated_share)},
                         {"residual sigma", config::FormatDouble(s.residual_sigma)},
                         {"seed", std::to_string(spec.seed)},
                         {"records per shard", std::to_string(spec.records_per_shard)}});
  return key;
}

LatentBuildReport BuildLatents(Detector* detector, const LatentSpec& spec, const std::string& dir,
                               double stop_after_s,
                               const std::function<void(std::int64_t)>& progress) {
  if (spec.records_per_shard < 1) throw MakeError("latent level: records per shard must be >= 1");
  const CacheKey key = LatentKey(*detector, spec);
  const TcmLayers tcm = fusion::LayersOf(*detector).tcm;
  Manifest m;
  if (fs::is_regular_file(dir + kManifest)) {
    m = ReadManifest(dir);
    RequireSameKey(dir, m.key, key);
  } else {
    fs::create_directories(dir);
    m.key = key;
    m.latent = tcm->codec()->latent();
    m.slots = tcm->config().slots;
  }
  const auto clips = ClipsOf(spec);
  LatentBuildReport report;
  const auto start = std::chrono::steady_clock::now();
  const std::int64_t per = spec.records_per_shard;
  const std::int64_t shards = (spec.records + per - 1) / per;
  for (std::int64_t shard = 0; shard < shards; ++shard) {
    const std::int64_t first = shard * per, count = std::min(per, spec.records - first);
    if (shard < static_cast<std::int64_t>(m.shards.size())) {
      report.kept += m.shards[static_cast<std::size_t>(shard)]["records"].get<std::int64_t>();
      if (progress) progress(first + count);
      continue;
    }
    std::vector<torch::Tensor> records;
    for (std::int64_t i = first; i < first + count; ++i) {
      records.push_back(
          JoinRecord(LatentRecordOf(detector, RecordSample(*detector, spec, clips, i))));
      if (progress) progress(i + 1);
    }
    std::ostringstream out;
    torch::save(records, out);
    const std::string bytes = out.str();
    const std::string file = ShardName(shard);
    WriteFileAtomically(dir + "/" + file, bytes);
    m.shards.push_back(
        {{"file", file}, {"records", count}, {"bytes", bytes.size()}, {"digest", Fnv1aHex(bytes)}});
    WriteManifest(dir, m);
    report.built += count;
    report.bytes += static_cast<std::int64_t>(bytes.size());
    report.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (stop_after_s > 0 && report.seconds >= stop_after_s) break;
  }
  return report;
}

std::shared_ptr<const LatentLevel> LatentLevel::Open(const std::string& dir,
                                                     const CacheKey& wanted) {
  if (!fs::is_regular_file(dir + kManifest)) {
    throw MakeError(dir, ": no latent level here (no ", kManifest + 1,
                    "; build one with codiff cache latents)");
  }
  const Manifest m = ReadManifest(dir);
  if (!wanted.empty()) RequireSameKey(dir, m.key, wanted);
  auto level = std::make_shared<LatentLevel>();
  level->dir_ = dir;
  level->key_ = m.key;
  level->digest_ = DigestOf(m.key);
  level->latent_ = m.latent;
  level->slots_ = m.slots;
  level->records_ = std::make_shared<Records>();
  for (const Json& entry : m.shards) {
    for (torch::Tensor& r : ReadShard(dir, entry)) {
      if (r.dim() != 3 || r.size(0) != RecordChannels(m.latent, m.slots)) {
        throw MakeError(dir, "/", entry["file"].get<std::string>(), ": a record of shape ",
                        r.sizes(), ", expected [", RecordChannels(m.latent, m.slots), ", H, W]");
      }
      level->records_->stored.push_back(std::move(r));
    }
  }
  if (level->records_->stored.empty()) throw MakeError(dir, ": a latent level without records");
  return level;
}

std::shared_ptr<const LatentLevel> LatentLevel::Open(const std::string& dir,
                                                     const Detector& weights) {
  if (!fs::is_regular_file(dir + kManifest)) return Open(dir, CacheKey{});
  CacheKey wanted = ReadManifest(dir).key;
  for (const auto& [field, value] : WeightFields(weights)) {
    for (auto& entry : wanted) {
      if (entry.first == field) entry.second = value;
    }
  }
  return Open(dir, wanted);
}

std::int64_t LatentLevel::size() const {
  return static_cast<std::int64_t>(records_->stored.size());
}

LatentRecord RecordOf(const LatentLevel& level, std::int64_t r) {
  return SplitRecord(level.records().stored.at(static_cast<std::size_t>(r)), level.latent(),
                     level.slots());
}

LatentRecord CropOf(const LatentLevel& level, std::int64_t r, std::int64_t y, std::int64_t x,
                    std::int64_t h, std::int64_t w) {
  const torch::Tensor& s = level.records().stored.at(static_cast<std::size_t>(r));
  if (y < 0 || x < 0 || y + h > s.size(1) || x + w > s.size(2)) {
    throw MakeError(level.dir(), ": crop [", y, ", ", y + h, ") x [", x, ", ", x + w,
                    ") outside a record of ", s.size(1), " x ", s.size(2));
  }
  return SplitRecord(s.slice(1, y, y + h).slice(2, x, x + w), level.latent(), level.slots());
}

std::int64_t LatentLevel::bytes() const {
  std::int64_t n = 0;
  for (const torch::Tensor& r : records_->stored) n += r.numel() * r.element_size();
  return n;
}

std::string LatentLevel::Describe() const {
  const torch::Tensor& r = records_->stored.front();
  std::ostringstream out;
  out << "latents " << dir_ << " (" << digest_ << ", " << size() << " records of [" << r.size(0)
      << ", " << r.size(1) << ", " << r.size(2) << "] fp16, " << bytes() / 1000000 << " MB)";
  return out.str();
}

}  // namespace codiff::pipeline::tcm
