#include "pipeline/drive/video.h"

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "lidar/bev_image.h"
#include "sim/base/error.h"
#include "sim/base/files.h"

namespace codiff::pipeline::drive {

namespace {
constexpr int kPixels = 640;
constexpr double kFramesPerSecond = 10.0;
}  // namespace

struct EpisodeVideo::Writer {
  cv::VideoWriter video;
  cv::Mat last;
  lidar::PointCloud sweep;
  std::vector<sim::Actor> actors;
  lidar::BevOptions options;
};

EpisodeVideo::EpisodeVideo(const std::string& path)
    : writer_(std::make_unique<Writer>()), path_(path) {
  CheckWritable(path);
  writer_->video.open(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), kFramesPerSecond,
                      cv::Size(kPixels, kPixels));
  if (!writer_->video.isOpened()) throw MakeError(path, ": cannot write a video there");
  writer_->options.pixels = kPixels;
  writer_->options.half_extent = 50.0;
}

EpisodeVideo::~EpisodeVideo() = default;

void EpisodeVideo::Add(const lidar::PointCloud& sweep, const sim::PlanarPose& ego,
                       const std::vector<sim::Actor>& actors, const std::vector<Track>& tracks,
                       const std::vector<Eigen::Vector2d>& plan,
                       const std::vector<Eigen::Vector2d>& marks, const std::string& caption) {
  lidar::BevOptions& options = writer_->options;
  options.overlay.clear();
  const double c = std::cos(ego.yaw), s = std::sin(ego.yaw);
  const auto local = [&](const Eigen::Vector2d& p) {
    const Eigen::Vector2d d = p - ego.position.head<2>();
    return std::make_pair(c * d.x() + s * d.y(), -s * d.x() + c * d.y());
  };
  for (const Track& t : tracks) {
    const auto [x, y] = local(t.position);
    options.overlay.push_back({x, y, t.length, t.width, t.yaw - ego.yaw, 0.0});
  }
  options.path.clear(), options.marks.clear();
  for (const Eigen::Vector2d& p : plan) options.path.push_back(local(p));
  for (const Eigen::Vector2d& p : marks) options.marks.push_back(local(p));
  options.caption = caption;
  const std::string png = lidar::EncodeBevPng(sweep, actors, options);
  writer_->last =
      cv::imdecode(std::vector<unsigned char>(png.begin(), png.end()), cv::IMREAD_COLOR);
  writer_->video.write(writer_->last);
  writer_->sweep = sweep;
  writer_->actors = actors;
}

void EpisodeVideo::Collision(const std::string& caption) {
  if (writer_->last.empty()) return;
  writer_->options.caption = caption;
  const std::string png = lidar::EncodeBevPng(writer_->sweep, writer_->actors, writer_->options);
  writer_->last =
      cv::imdecode(std::vector<unsigned char>(png.begin(), png.end()), cv::IMREAD_COLOR);
  for (int i = 0; i < static_cast<int>(kFramesPerSecond); ++i) writer_->video.write(writer_->last);
  WriteFileAtomically(path_ + ".png", png);
}

}  // namespace codiff::pipeline::drive
