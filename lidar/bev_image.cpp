#include "lidar/bev_image.h"

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "lidar/materials.h"
#include "sim/base/error.h"
#include "sim/base/files.h"

namespace codiff::lidar {

namespace {

cv::Scalar LabelColour(std::int32_t label) {
  if (label >= 0) {
    // A bright hue per actor (golden-angle spacing), BGR.
    const double hue = std::fmod(label * 137.508, 360.0);
    cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(hue / 2, 200, 255)), bgr;
    cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
    const cv::Vec3b c = bgr.at<cv::Vec3b>(0, 0);
    return {static_cast<double>(c[0]), static_cast<double>(c[1]), static_cast<double>(c[2])};
  }
  switch (static_cast<SurfaceClass>(label)) {
    case SurfaceClass::kRoad:
      return {90, 90, 90};
    case SurfaceClass::kLaneMarking:
      return {230, 230, 230};
    case SurfaceClass::kSidewalk:
      return {150, 150, 160};
    case SurfaceClass::kTerrain:
      return {40, 70, 90};
    case SurfaceClass::kBuilding:
      return {80, 140, 220};
    case SurfaceClass::kVegetation:
      return {60, 180, 60};
    case SurfaceClass::kPole:
      return {0, 220, 255};
    case SurfaceClass::kSign:
      return {255, 0, 255};
    case SurfaceClass::kWeatherNoise:
      return {255, 200, 120};
  }
  return {255, 255, 255};
}

// The picture's pixels: the sensor frame (x forward, y left) to the image (x up, y left),
// u = c - y s, v = c - x s.
struct BevCanvas {
  int n;         // image side, px
  double scale;  // px per metre

  cv::Point2f ToPixel(double x, double y) const {
    return cv::Point2f(static_cast<float>(n / 2.0 - y * scale),
                       static_cast<float>(n / 2.0 - x * scale));
  }
};

// The corners, in pixels, of a `length` x `width` box centred at (x, y) and turned by `yaw`: front
// left, front right, rear right, rear left.
std::vector<cv::Point> BoxCorners(const BevCanvas& canvas, double x, double y, double length,
                                  double width, double yaw) {
  const double cy = std::cos(yaw), sy = std::sin(yaw);
  std::vector<cv::Point> corners;
  for (const auto& [u, v] : {std::pair{1, 1}, {1, -1}, {-1, -1}, {-1, 1}}) {
    corners.push_back(canvas.ToPixel(x + 0.5 * (u * length * cy - v * width * sy),
                                     y + 0.5 * (u * length * sy + v * width * cy)));
  }
  return corners;
}

// Draws the box's outline and a tick from its front face to its centre (the heading).
void DrawBox(const BevCanvas& canvas, const std::vector<cv::Point>& corners, double x, double y,
             const cv::Scalar& colour, int thickness, cv::Mat* image) {
  cv::polylines(*image, corners, true, colour, thickness, cv::LINE_AA);
  cv::line(*image, (corners[0] + corners[1]) / 2, canvas.ToPixel(x, y), colour, 1, cv::LINE_AA);
}

// Draws the points in their labels' colours; returns the actors they hit.
std::set<std::int32_t> DrawPoints(const BevCanvas& canvas, const PointCloud& cloud,
                                  cv::Mat* image) {
  const int n = canvas.n;
  std::set<std::int32_t> hit;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const cv::Point2f p = canvas.ToPixel(cloud.x[i], cloud.y[i]);
    if (p.x < 0 || p.y < 0 || p.x >= n || p.y >= n) continue;
    const cv::Scalar colour = LabelColour(cloud.label[i]);
    if (cloud.label[i] >= 0) {
      cv::circle(*image, p, 1, colour, -1);  // actors stand out from the ground
      hit.insert(cloud.label[i]);
    } else {
      image->at<cv::Vec3b>(static_cast<int>(p.y), static_cast<int>(p.x)) =
          cv::Vec3b(colour[0], colour[1], colour[2]);
    }
  }
  return hit;
}

// Draws the actors' boxes near the sensor: green where the sweep hit them, dull red elsewhere.
void DrawActors(const BevCanvas& canvas, const PointCloud& cloud,
                const std::vector<sim::Actor>& actors, const std::set<std::int32_t>& hit,
                double half_extent, cv::Mat* image) {
  const Eigen::Isometry3d X_L_W = cloud.pose.ToIsometry().inverse();
  for (const sim::Actor& actor : actors) {
    const Eigen::Vector3d c = X_L_W * actor.center;
    if (std::fabs(c.x()) > half_extent + 10 || std::fabs(c.y()) > half_extent + 10) continue;
    const std::vector<cv::Point> corners = BoxCorners(canvas, c.x(), c.y(), actor.size.x(),
                                                      actor.size.y(), actor.yaw - cloud.pose.yaw);
    const bool seen = hit.count(actor.uid) > 0;
    DrawBox(canvas, corners, c.x(), c.y(), seen ? cv::Scalar(80, 255, 80) : cv::Scalar(70, 70, 160),
            seen ? 2 : 1, image);
  }
}

}  // namespace

std::string EncodeBevPng(const PointCloud& cloud, const std::vector<sim::Actor>& actors,
                         const BevOptions& options) {
  const BevCanvas canvas{options.pixels, options.pixels / (2.0 * options.half_extent)};
  cv::Mat image(canvas.n, canvas.n, CV_8UC3, cv::Scalar(18, 18, 18));
  for (int r = 20; r <= options.half_extent; r += 20) {
    cv::circle(image, canvas.ToPixel(0, 0), static_cast<int>(r * canvas.scale),
               cv::Scalar(45, 45, 45), 1, cv::LINE_AA);
  }
  const std::set<std::int32_t> hit = DrawPoints(canvas, cloud, &image);
  DrawActors(canvas, cloud, actors, hit, options.half_extent, &image);
  for (const BevOverlayBox& b : options.overlay) {
    const std::vector<cv::Point> corners = BoxCorners(canvas, b.x, b.y, b.length, b.width, b.yaw);
    DrawBox(canvas, corners, b.x, b.y, cv::Scalar(0, 140, 255), 1, &image);
  }
  for (std::size_t i = 1; i < options.path.size(); ++i) {
    const auto& [x0, y0] = options.path[i - 1];
    const auto& [x1, y1] = options.path[i];
    cv::line(image, canvas.ToPixel(x0, y0), canvas.ToPixel(x1, y1), cv::Scalar(255, 220, 0), 2,
             cv::LINE_AA);
  }
  for (const auto& [x, y] : options.marks) {
    cv::circle(image, canvas.ToPixel(x, y), 5, cv::Scalar(0, 230, 255), 1, cv::LINE_AA);
  }
  cv::circle(image, canvas.ToPixel(0, 0), 4, cv::Scalar(0, 0, 255), -1, cv::LINE_AA);
  if (!options.caption.empty()) {
    cv::putText(image, options.caption, cv::Point(12, 56), cv::FONT_HERSHEY_SIMPLEX, 0.6,
                cv::Scalar(0, 140, 255), 1, cv::LINE_AA);
  }
  cv::putText(image, cloud.sensor + "  " + std::to_string(cloud.size()) + " points",
              cv::Point(12, 28), cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(220, 220, 220), 1,
              cv::LINE_AA);
  std::vector<unsigned char> png;
  if (!cv::imencode(".png", image, png)) throw MakeError("cannot encode the picture as PNG");
  return std::string(png.begin(), png.end());
}

void WriteBevPng(const std::string& path, const PointCloud& cloud,
                 const std::vector<sim::Actor>& actors, const BevOptions& options) {
  WriteFileAtomically(path, EncodeBevPng(cloud, actors, options));
}

}  // namespace codiff::lidar
