#pragma once
// A closed-loop episode's bird's-eye video (codiff drive --video): each tick the ego's sweep, the
// true actors (lidar/bev_image.h), in orange the tracks the planner drove on, in cyan the route
// its command covers in the next 3 s, its conflict points as yellow rings, with the tick, the
// ego's speed and the planner's rule; the frame of a collision is held for a second and also
// written as a PNG beside the video.
#include <memory>
#include <string>
#include <vector>

#include "lidar/point_cloud.h"
#include "pipeline/drive/planner.h"
#include "sim/world_state.h"

namespace codiff::pipeline::drive {

class EpisodeVideo {
 public:
  /// Writes `path` (Motion-JPEG in AVI, 10 frames/s). @throws codiff::Error if it cannot.
  explicit EpisodeVideo(const std::string& path);
  ~EpisodeVideo();
  EpisodeVideo(const EpisodeVideo&) = delete;
  EpisodeVideo& operator=(const EpisodeVideo&) = delete;

  /// One tick: `tracks`, `plan` (a polyline) and `marks` in the world frame, drawn in the
  /// ego's LiDAR frame `ego`.
  void Add(const lidar::PointCloud& sweep, const sim::PlanarPose& ego,
           const std::vector<sim::Actor>& actors, const std::vector<Track>& tracks,
           const std::vector<Eigen::Vector2d>& plan, const std::vector<Eigen::Vector2d>& marks,
           const std::string& caption);
  /// The last frame again for a second, marked, and as PATH.png.
  void Collision(const std::string& caption);

 private:
  struct Writer;
  std::unique_ptr<Writer> writer_;
  std::string path_;
};

}  // namespace codiff::pipeline::drive
