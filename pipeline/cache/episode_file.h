#pragma once
// One simulated episode's frames on disk, for training: written once by the frame cache
// (frame_cache.h), read back in any order, frame by frame. Lossless: the points, poses and actors
// read equal those written, bit for bit, so every training sample made of a cached frame equals
// the one made of the live frame. Not stored: each point's ring and time (no training path
// reads them; the clouds read back have them as zeros).
//
// Layout (little-endian; "str" = u32 length + bytes; a pose = f64 x, y, z, yaw):
//
//   header   "CDFCACHE", u32 format (kEpisodeFileFormat), str key digest, i64 seed, str scenario
//   record*  u64 n, n bytes of body, u64 Fnv1a(body)
//   trailer  u64 count, count x (u64 record offset, i64 tick, u8 history_only), u64 Fnv1a of the
//            trailer so far, u64 offset of the trailer, "CDFCEND\0"
//
// A record's body is one frame:
//   i64 tick, f64 time, u8 history_only,
//   u32 actors x (str id, i32 uid, u8 class, f64 center[3], size[3], yaw, speed, velocity[3]),
//   u32 agents x (i32 id, u8 kind, i32 actor_uid, pose lidar, pose vehicle, f64 speed,
//                 str sensor, i32 rings, i32 columns, f64 stamp, pose cloud pose, u64 n,
//                 f32 x[n], f32 y[n], f32 z[n], f32 intensity[n], i32 label[n])
//
// The last 16 bytes locate the trailer: a file without them was cut short and is never read.
// A record whose checksum fails is an error naming the file and the record, never zeros.

#include <cstdint>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/frames.h"

namespace codiff {
class AtomicOutput;
}

namespace codiff::pipeline {

inline constexpr std::uint32_t kEpisodeFileFormat = 1;

/// Writes an episode file under a temporary name; Commit() writes the trailer and renames it
/// into place. Destroyed without Commit() (an error, an interrupt), it leaves nothing.
class EpisodeWriter {
 public:
  EpisodeWriter(const std::string& path, const std::string& key_digest, std::int64_t seed,
                const std::string& scenario);
  ~EpisodeWriter();
  EpisodeWriter(const EpisodeWriter&) = delete;
  EpisodeWriter& operator=(const EpisodeWriter&) = delete;

  void Append(const CooperativeFrame& frame);
  /// @throws codiff::Error on any write failure (the file is then not there).
  void Commit();
  /// Bytes written so far.
  std::uint64_t bytes() const { return offset_; }

 private:
  struct Entry {
    std::uint64_t offset;
    std::int64_t tick;
    bool history_only;
  };
  std::unique_ptr<AtomicOutput> out_;
  std::vector<Entry> entries_;
  std::uint64_t offset_ = 0;
};

/// An episode file opened for reading: the header and trailer are checked here, each record's
/// checksum when it is read.
class EpisodeReader {
 public:
  /// @throws codiff::Error naming `path` if it is missing, of another format, or cut short.
  explicit EpisodeReader(const std::string& path);

  std::size_t records() const { return ticks_.size(); }
  std::int64_t tick(std::size_t r) const { return ticks_.at(r); }
  bool history_only(std::size_t r) const { return history_.at(r); }
  const std::string& key_digest() const { return key_digest_; }
  std::int64_t seed() const { return seed_; }
  const std::string& scenario() const { return scenario_; }
  const std::string& path() const { return path_; }

  /// Record r's frame. @throws codiff::Error naming the file and record if it is damaged.
  CooperativeFrame Read(std::size_t r);

 private:
  std::string path_;
  std::ifstream in_;
  std::string key_digest_;
  std::int64_t seed_ = 0;
  std::string scenario_;
  std::uint64_t trailer_at_ = 0;
  std::vector<std::uint64_t> offsets_;
  std::vector<std::int64_t> ticks_;
  std::vector<bool> history_;
};

}  // namespace codiff::pipeline
