#include "pipeline/cache/episode_file.h"

#include <cstring>
#include <type_traits>

#include "sim/base/error.h"
#include "sim/base/files.h"

namespace codiff::pipeline {

namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "episode files are little-endian; this reader copies bytes as they are");

constexpr char kMagic[8] = {'C', 'D', 'F', 'C', 'A', 'C', 'H', 'E'};
constexpr char kEndMagic[8] = {'C', 'D', 'F', 'C', 'E', 'N', 'D', '\0'};

// Appends plain values to a byte string, as episode_file.h lays them out.
class Bytes {
 public:
  template <typename T>
  void Put(T value) {
    static_assert(std::is_arithmetic_v<T>, "plain numbers only");
    const auto at = bytes_.size();
    bytes_.resize(at + sizeof(T));
    std::memcpy(&bytes_[at], &value, sizeof(T));
  }
  void Put(const std::string& text) {
    Put(static_cast<std::uint32_t>(text.size()));
    bytes_ += text;
  }
  template <typename T>
  void PutArray(const std::vector<T>& values) {
    bytes_.append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
  }
  void Put(const sim::PlanarPose& pose) {
    for (int i = 0; i < 3; ++i) Put(pose.position[i]);
    Put(pose.yaw);
  }
  void Put(const Eigen::Vector3d& v) {
    for (int i = 0; i < 3; ++i) Put(v[i]);
  }
  const std::string& str() const { return bytes_; }

 private:
  std::string bytes_;
};

// Reads them back; running past the end is an error naming `what`.
class Parser {
 public:
  Parser(const char* data, std::size_t size, std::string what)
      : p_(data), end_(data + size), what_(std::move(what)) {}
  template <typename T>
  T Get() {
    T value;
    std::memcpy(&value, Take(sizeof(T)), sizeof(T));
    return value;
  }
  std::string GetString() {
    const auto n = Get<std::uint32_t>();
    return std::string(Take(n), n);
  }
  template <typename T>
  std::vector<T> GetArray(std::size_t n) {
    if (n > left() / sizeof(T)) throw MakeError(what_, ": ends too early");
    std::vector<T> values(n);
    if (n > 0) std::memcpy(values.data(), Take(n * sizeof(T)), n * sizeof(T));
    return values;
  }
  /// A count of items of at least `bytes_each` bytes that follow: more than the bytes left hold
  /// is an error, not an allocation.
  std::size_t GetCount(std::size_t bytes_each) {
    const auto n = Get<std::uint32_t>();
    if (n > left() / bytes_each) throw MakeError(what_, ": ends too early");
    return n;
  }
  std::size_t left() const { return static_cast<std::size_t>(end_ - p_); }
  sim::PlanarPose GetPose() {
    sim::PlanarPose pose;
    pose.position = GetVector();
    pose.yaw = Get<double>();
    return pose;
  }
  Eigen::Vector3d GetVector() {
    Eigen::Vector3d v;
    for (int i = 0; i < 3; ++i) v[i] = Get<double>();
    return v;
  }
  bool done() const { return p_ == end_; }
  Error Damaged(const char* field) const { return MakeError(what_, ": is damaged (", field, ")"); }

 private:
  const char* Take(std::size_t n) {
    if (static_cast<std::size_t>(end_ - p_) < n) throw MakeError(what_, ": ends too early");
    const char* at = p_;
    p_ += n;
    return at;
  }
  const char* p_;
  const char* end_;
  std::string what_;
};

std::string FrameBody(const CooperativeFrame& frame) {
  Bytes b;
  b.Put(frame.tick);
  b.Put(frame.time);
  b.Put(static_cast<std::uint8_t>(frame.history_only));
  b.Put(static_cast<std::uint32_t>(frame.actors.size()));
  for (const sim::Actor& a : frame.actors) {
    b.Put(a.id);
    b.Put(static_cast<std::int32_t>(a.uid));
    b.Put(static_cast<std::uint8_t>(a.cls));
    b.Put(a.center);
    b.Put(a.size);
    b.Put(a.yaw);
    b.Put(a.speed);
    b.Put(a.velocity);
  }
  b.Put(static_cast<std::uint32_t>(frame.agents.size()));
  for (const AgentFrame& agent : frame.agents) {
    b.Put(static_cast<std::int32_t>(agent.id));
    b.Put(static_cast<std::uint8_t>(agent.kind));
    b.Put(static_cast<std::int32_t>(agent.actor_uid));
    b.Put(agent.lidar);
    b.Put(agent.vehicle);
    b.Put(agent.speed);
    const lidar::PointCloud& c = agent.cloud;
    b.Put(c.sensor);
    b.Put(static_cast<std::int32_t>(c.rings));
    b.Put(static_cast<std::int32_t>(c.columns));
    b.Put(c.stamp);
    b.Put(c.pose);
    b.Put(static_cast<std::uint64_t>(c.size()));
    if (c.y.size() != c.size() || c.z.size() != c.size() || c.intensity.size() != c.size() ||
        c.label.size() != c.size()) {
      throw MakeError("frame cache: tick ", frame.tick, ", agent ", agent.id,
                      ": the cloud's x, y, z, intensity and label differ in length");
    }
    b.PutArray(c.x);
    b.PutArray(c.y);
    b.PutArray(c.z);
    b.PutArray(c.intensity);
    b.PutArray(c.label);
  }
  return b.str();
}

sim::Actor ParseActor(Parser* p) {
  sim::Actor a;
  a.id = p->GetString();
  a.uid = p->Get<std::int32_t>();
  const auto cls = p->Get<std::uint8_t>();
  if (cls > static_cast<std::uint8_t>(sim::ActorClass::kBicycle)) throw p->Damaged("actor class");
  a.cls = static_cast<sim::ActorClass>(cls);
  a.center = p->GetVector();
  a.size = p->GetVector();
  a.yaw = p->Get<double>();
  a.speed = p->Get<double>();
  a.velocity = p->GetVector();
  return a;
}

AgentFrame ParseAgent(Parser* p) {
  AgentFrame agent;
  agent.id = p->Get<std::int32_t>();
  const auto kind = p->Get<std::uint8_t>();
  if (kind > static_cast<std::uint8_t>(sim::AgentKind::kRsu)) throw p->Damaged("agent kind");
  agent.kind = static_cast<sim::AgentKind>(kind);
  agent.actor_uid = p->Get<std::int32_t>();
  agent.lidar = p->GetPose();
  agent.vehicle = p->GetPose();
  agent.speed = p->Get<double>();
  lidar::PointCloud& c = agent.cloud;
  c.sensor = p->GetString();
  c.rings = p->Get<std::int32_t>();
  c.columns = p->Get<std::int32_t>();
  c.stamp = p->Get<double>();
  c.pose = p->GetPose();
  const auto n = static_cast<std::size_t>(p->Get<std::uint64_t>());
  c.x = p->GetArray<float>(n);
  c.y = p->GetArray<float>(n);
  c.z = p->GetArray<float>(n);
  c.intensity = p->GetArray<float>(n);
  c.label = p->GetArray<std::int32_t>(n);
  // Not stored: zeros, so that code indexing them per point stays in bounds.
  c.ring.assign(n, 0);
  c.time.assign(n, 0.0f);
  return agent;
}

CooperativeFrame ParseFrame(Parser* p) {
  CooperativeFrame frame;
  frame.tick = p->Get<std::int64_t>();
  frame.time = p->Get<double>();
  frame.history_only = p->Get<std::uint8_t>() != 0;
  frame.actors.resize(p->GetCount(4 + 4 + 1 + 11 * 8));
  for (sim::Actor& a : frame.actors) a = ParseActor(p);
  frame.agents.resize(p->GetCount(4 + 1 + 4 + 9 * 8 + 4 + 4 + 4 + 5 * 8 + 8));
  for (AgentFrame& agent : frame.agents) agent = ParseAgent(p);
  return frame;
}

void WriteBytes(std::ostream& out, const std::string& bytes) {
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string ReadBytes(std::ifstream& in, std::uint64_t offset, std::uint64_t n,
                      const std::string& what) {
  std::string bytes(n, '\0');
  in.clear();
  in.seekg(static_cast<std::streamoff>(offset));
  in.read(bytes.data(), static_cast<std::streamsize>(n));
  if (!in) throw MakeError(what, ": cannot be read (the file is shorter than it says)");
  return bytes;
}

}  // namespace

EpisodeWriter::EpisodeWriter(const std::string& path, const std::string& key_digest,
                             std::int64_t seed, const std::string& scenario)
    : out_(std::make_unique<AtomicOutput>(path)) {
  Bytes header;
  for (char c : kMagic) header.Put(c);
  header.Put(kEpisodeFileFormat);
  header.Put(key_digest);
  header.Put(seed);
  header.Put(scenario);
  WriteBytes(out_->stream(), header.str());
  offset_ = header.str().size();
}

EpisodeWriter::~EpisodeWriter() = default;

void EpisodeWriter::Append(const CooperativeFrame& frame) {
  const std::string body = FrameBody(frame);
  Bytes record;
  record.Put(static_cast<std::uint64_t>(body.size()));
  WriteBytes(out_->stream(), record.str());
  WriteBytes(out_->stream(), body);
  Bytes sum;
  sum.Put(Fnv1a(body));
  WriteBytes(out_->stream(), sum.str());
  entries_.push_back({offset_, frame.tick, frame.history_only});
  offset_ += record.str().size() + body.size() + sum.str().size();
}

void EpisodeWriter::Commit() {
  Bytes trailer;
  trailer.Put(static_cast<std::uint64_t>(entries_.size()));
  for (const Entry& e : entries_) {
    trailer.Put(e.offset);
    trailer.Put(e.tick);
    trailer.Put(static_cast<std::uint8_t>(e.history_only));
  }
  trailer.Put(Fnv1a(trailer.str()));
  trailer.Put(offset_);
  for (char c : kEndMagic) trailer.Put(c);
  WriteBytes(out_->stream(), trailer.str());
  offset_ += trailer.str().size();
  out_->Commit();
}

EpisodeReader::EpisodeReader(const std::string& path) : path_(path), in_(path, std::ios::binary) {
  if (!in_) throw MakeError(path, ": cannot open the episode file");
  in_.seekg(0, std::ios::end);
  const auto size = static_cast<std::uint64_t>(in_.tellg());
  const std::string cut = path + ": cut short (no trailer at its end; build it again)";
  if (size < 8 + 4 + 16) throw Error(cut);
  const std::string end = ReadBytes(in_, size - 16, 16, path);
  if (std::memcmp(end.data() + 8, kEndMagic, 8) != 0) throw Error(cut);
  std::uint64_t trailer_at = 0;
  std::memcpy(&trailer_at, end.data(), 8);
  if (trailer_at + 8 + 8 + 16 > size) throw Error(cut);
  const std::string trailer = ReadBytes(in_, trailer_at, size - 16 - trailer_at, path);
  Parser t(trailer.data(), trailer.size(), path + ": trailer");
  const auto count = t.Get<std::uint64_t>();
  const std::size_t entry_bytes = 8 + 8 + 1;
  if (count > (trailer.size() - 16) / entry_bytes) throw Error(cut);
  trailer_at_ = trailer_at;
  for (std::uint64_t i = 0; i < count; ++i) {
    offsets_.push_back(t.Get<std::uint64_t>());
    if (offsets_.back() + 16 > trailer_at || (i > 0 && offsets_.back() <= offsets_[i - 1])) {
      throw MakeError(path, ": the trailer is damaged (record offsets); build the episode again");
    }
    ticks_.push_back(t.Get<std::int64_t>());
    history_.push_back(t.Get<std::uint8_t>() != 0);
  }
  const std::size_t summed = 8 + count * entry_bytes;
  if (t.Get<std::uint64_t>() != Fnv1a(trailer.substr(0, summed))) {
    throw MakeError(path, ": the trailer is damaged (checksum); build the episode again");
  }
  const std::string header = ReadBytes(in_, 0, std::min<std::uint64_t>(size, 4096), path);
  Parser h(header.data(), header.size(), path + ": header");
  for (char c : kMagic) {
    if (h.Get<char>() != c) throw MakeError(path, ": not an episode file of a frame cache");
  }
  const auto format = h.Get<std::uint32_t>();
  if (format != kEpisodeFileFormat) {
    throw MakeError(path, ": episode file format ", format, "; this codiff reads ",
                    kEpisodeFileFormat, ": build the cache again");
  }
  key_digest_ = h.GetString();
  seed_ = h.Get<std::int64_t>();
  scenario_ = h.GetString();
}

CooperativeFrame EpisodeReader::Read(std::size_t r) {
  const std::string what =
      path_ + ": record " + std::to_string(r) + " (tick " + std::to_string(ticks_.at(r)) + ")";
  const std::string head = ReadBytes(in_, offsets_[r], 8, what);
  std::uint64_t n = 0;
  std::memcpy(&n, head.data(), 8);
  const std::uint64_t next = r + 1 < offsets_.size() ? offsets_[r + 1] : trailer_at_;
  if (n != next - offsets_[r] - 16) throw MakeError(what, ": is damaged (its length)");
  std::string body = ReadBytes(in_, offsets_[r] + 8, n + 8, what);
  std::uint64_t sum = 0;
  std::memcpy(&sum, body.data() + n, 8);
  body.resize(n);
  if (sum != Fnv1a(body)) throw MakeError(what, ": is damaged (checksum)");
  Parser p(body.data(), body.size(), what);
  CooperativeFrame frame = ParseFrame(&p);
  if (!p.done()) throw MakeError(what, ": holds more than one frame");
  if (frame.tick != ticks_[r] || frame.history_only != history_[r]) {
    throw MakeError(what, ": is damaged (its tick differs from the trailer's)");
  }
  return frame;
}

}  // namespace codiff::pipeline
