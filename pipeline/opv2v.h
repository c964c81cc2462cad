#pragma once
// Cooperative datasets in the OPV2V / V2XSet layout that OpenCOOD-family loaders read unchanged:
//
//   <root>/<split>/<scenario>/<cav_id>/%06d.yaml   per agent per frame (RSUs: negative ids)
//   <root>/<split>/<scenario>/<cav_id>/%06d.pcd    its sweep, x y z rgb (intensity in red), in
//                                                  CARLA's left-handed sensor frame (y right)
//   <root>/<split>/<scenario>/data_protocol.yaml   the effective scenario
//
// Conventions of the files: CARLA's left-handed world (x, y flipped to -y, z up), degrees, poses
// as [x, y, z, roll, yaw, pitch], ego_speed and vehicle speeds in km/h, `vehicles` = the actors hit
// by >= 1 of that agent's points, with location (ground centre), center (offset to the box centre),
// angle [roll, yaw, pitch] and extent (half sizes); V2XSet's `RSU` flag. predicted_ego_pos equals
// true_ego_pos: noise is the channel's job at consumption time, never baked into files.
//
// What OPV2V lacks goes into files its loaders ignore (no .yaml suffix, no folders):
//   <cav_id>/%06d_points.bin   ring, time and label of every point (codiff extension)
//   world_%06d.json            every actor (seen or not) and every agent's true pose, in codiff's
//                              right-handed world frame; the size and checksum of every file of
//                              the frame (written last: it marks the frame complete)
//   manifest.json              frames, agents, file sizes and checksums, the effective scenario

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "pipeline/frames.h"
#include "sim/scenario.h"

namespace codiff::pipeline {

struct Opv2vOptions {
  bool binary_pcd = false;  ///< binary PCD (same fields) instead of OPV2V's ASCII
};

/// Left-handed CARLA <-> right-handed codiff, in one place: (x, y, z, yaw) -> (x, -y, z, -yaw).
struct CarlaPose {
  double x, y, z, yaw_degrees;
};
CarlaPose ToCarla(const Eigen::Vector3d& position, double yaw);
void FromCarla(const CarlaPose& carla, Eigen::Vector3d* position, double* yaw);

/// What a resumed run finds of one frame on disk.
enum class FrameState {
  kMissing,   ///< not written yet
  kDamaged,   ///< a file missing, or its size or checksum differs from what the frame recorded
  kComplete,  ///< every agent's files as written
};

class Opv2vWriter {
 public:
  /// Writes under <root>/<split>/<scenario.name>/; `split` is train | validate | test. A folder
  /// that already holds frames is resumed only by the same run: same effective scenario and seed
  /// (more frames are fine) and the same PCD encoding, as its data_protocol.yaml tells.
  /// @throws codiff::Error on a bad split, an unwritable folder, a folder of another run, or one
  /// holding frames without the data_protocol.yaml that says which run made them.
  Opv2vWriter(const std::string& root, const std::string& split, const sim::Scenario& scenario,
              const Opv2vOptions& options);

  const std::string& scenario_dir() const { return dir_; }

  /// Whether every listed agent's files of this tick are on disk as written (sizes and FNV-1a
  /// checksums against those the frame's world file recorded). A resumed run skips complete
  /// frames and writes missing or damaged ones again.
  FrameState Check(std::int64_t tick, const std::vector<int>& agent_ids) const;

  /// Writes the frame's files, each atomically; the world file, with every file's size and
  /// checksum, last, so that Check() finds only frames whose every file is in place.
  void Write(const CooperativeFrame& frame);

  /// Writes manifest.json over every frame file now on disk, for `ticks` frames.
  /// @returns the bytes of all agent-frame files (yaml + pcd + side files).
  std::uint64_t WriteManifest(std::int64_t ticks, std::int64_t seed) const;

 private:
  std::string AgentDir(int id) const;
  void CheckSameRun() const;
  std::string dir_;
  sim::Scenario scenario_;
  Opv2vOptions options_;
};

/// The PCD bytes OPV2V ships: x y z as F, rgb as a packed U (intensity · 255 in every channel).
std::string EncodeOpv2vPcd(const lidar::PointCloud& cloud, bool binary);

/// Reads one scenario folder of an OPV2V/V2XSet tree (ours or a real download) into frames in
/// codiff's right-handed world frame, sorted by timestamp; agents sorted as the loaders do (CAV
/// folders ascending by id, so the first is the ego; RSUs, with negative ids, last).
/// @throws codiff::Error naming the file for missing or malformed YAML/PCD, or CAV folders whose
///         timestamps disagree.
std::vector<CooperativeFrame> ReadOpv2vScenario(const std::string& scenario_dir);

/// Parses one agent's YAML (<cav_id>/%06d.yaml) as ReadOpv2vScenario does, into codiff's frame:
/// poses, kind (RSU flag or negative `id`), speed; every listed vehicle goes into `actors` by
/// uid (the first listing of a uid wins). The returned agent has no points. `yaml_path` names the
/// file in messages. @throws codiff::Error naming the file and field for malformed YAML.
AgentFrame ParseOpv2vAgentYaml(const std::string& text, const std::string& yaml_path, int id,
                               std::map<int, sim::Actor>* actors);

}  // namespace codiff::pipeline
