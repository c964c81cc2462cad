#include "pipeline/line_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "sim/base/error.h"
#include "sim/base/files.h"

namespace codiff::pipeline {

namespace {

// Distinct colours (BGR), in order of the series.
const cv::Scalar kColours[] = {{180, 119, 31},  {14, 127, 255}, {44, 160, 44},   {40, 39, 214},
                               {189, 103, 148}, {75, 86, 140},  {194, 119, 227}, {127, 127, 127},
                               {34, 189, 188},  {207, 190, 23}};

std::string Number(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g", v);
  return text;
}

// The image's size and margins (px).
constexpr int kWidth = 900, kHeight = 560, kLeft = 80, kRight = 200, kTop = 50, kBottom = 70;
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

// The data's ranges and where a value lands in the image.
struct PlotArea {
  double x_min, x_max, y_min, y_max;

  int Px(double x) const {
    return kLeft + static_cast<int>((x - x_min) / (x_max - x_min) * (kWidth - kLeft - kRight));
  }
  int Py(double y) const {
    return kHeight - kBottom -
           static_cast<int>((y - y_min) / (y_max - y_min) * (kHeight - kTop - kBottom));
  }
};

// The ranges of `xs` and of the series' finite values, the y axis in steps of 0.05 around the
// data; refuses a series that does not match `xs`, and nothing to plot.
PlotArea AreaOf(const std::string& path, const std::vector<double>& xs,
                const std::vector<PlotSeries>& series) {
  double y_min = std::numeric_limits<double>::infinity(), y_max = -y_min;
  for (const PlotSeries& s : series) {
    if (s.y.size() != xs.size()) {
      throw MakeError(path, ": series '", s.name, "' has ", s.y.size(), " values for ", xs.size(),
                      " x values");
    }
    for (const double y : s.y) {
      if (std::isfinite(y)) y_min = std::min(y_min, y), y_max = std::max(y_max, y);
    }
  }
  if (xs.empty() || !std::isfinite(y_min)) throw MakeError(path, ": nothing to plot");
  y_min = std::floor(y_min * 20 - 1) / 20, y_max = std::ceil(y_max * 20 + 1) / 20;
  const double x_min = *std::min_element(xs.begin(), xs.end());
  double x_max = *std::max_element(xs.begin(), xs.end());
  if (x_max == x_min) x_max = x_min + 1;
  return {x_min, x_max, y_min, y_max};
}

// Draws the grid, its numbers, the frame, the title and the axes' labels.
void DrawAxes(const PlotArea& a, const PlotLabels& labels, const std::vector<double>& xs,
              cv::Mat* image) {
  const cv::Scalar grey(200, 200, 200), black(0, 0, 0);
  for (double y = a.y_min; y <= a.y_max + 1e-9; y += 0.05) {
    cv::line(*image, {kLeft, a.Py(y)}, {kWidth - kRight, a.Py(y)}, grey, 1);
    cv::putText(*image, Number(std::round(y * 100) / 100), {10, a.Py(y) + 5}, kFont, 0.45, black, 1,
                cv::LINE_AA);
  }
  for (const double x : xs) {
    cv::line(*image, {a.Px(x), kTop}, {a.Px(x), kHeight - kBottom}, grey, 1);
    cv::putText(*image, Number(x), {a.Px(x) - 12, kHeight - kBottom + 20}, kFont, 0.45, black, 1,
                cv::LINE_AA);
  }
  cv::rectangle(*image, {kLeft, kTop}, {kWidth - kRight, kHeight - kBottom}, black, 1);
  cv::putText(*image, labels.title, {kLeft, 30}, kFont, 0.65, black, 1, cv::LINE_AA);
  cv::putText(*image, labels.x, {(kLeft + kWidth - kRight) / 2 - 40, kHeight - 20}, kFont, 0.55,
              black, 1, cv::LINE_AA);
  cv::putText(*image, labels.y, {10, kTop - 10}, kFont, 0.5, black, 1, cv::LINE_AA);
}

// Draws series `k`: its finite points, lines between neighbours, and its entry in the legend.
void DrawSeries(const PlotArea& a, const std::vector<double>& xs, const PlotSeries& s,
                std::size_t k, cv::Mat* image) {
  const cv::Scalar colour = kColours[k % (sizeof(kColours) / sizeof(kColours[0]))];
  for (std::size_t i = 0; i < xs.size(); ++i) {
    if (!std::isfinite(s.y[i])) continue;
    const cv::Point p(a.Px(xs[i]), a.Py(s.y[i]));
    cv::circle(*image, p, 4, colour, cv::FILLED, cv::LINE_AA);
    if (i + 1 < xs.size() && std::isfinite(s.y[i + 1])) {
      cv::line(*image, p, {a.Px(xs[i + 1]), a.Py(s.y[i + 1])}, colour, 2, cv::LINE_AA);
    }
  }
  const int ly = kTop + 20 + 24 * static_cast<int>(k);
  cv::line(*image, {kWidth - kRight + 15, ly - 5}, {kWidth - kRight + 45, ly - 5}, colour, 2,
           cv::LINE_AA);
  cv::putText(*image, s.name, {kWidth - kRight + 52, ly}, kFont, 0.5, cv::Scalar(0, 0, 0), 1,
              cv::LINE_AA);
}

}  // namespace

void WriteLinePlotPng(const std::string& path, const PlotLabels& labels,
                      const std::vector<double>& xs, const std::vector<PlotSeries>& series) {
  const PlotArea area = AreaOf(path, xs, series);
  cv::Mat image(kHeight, kWidth, CV_8UC3, cv::Scalar(255, 255, 255));
  DrawAxes(area, labels, xs, &image);
  for (std::size_t k = 0; k < series.size(); ++k) DrawSeries(area, xs, series[k], k, &image);
  std::vector<unsigned char> png;
  if (!cv::imencode(".png", image, png))
    throw MakeError(path, ": cannot encode the picture as PNG");
  WriteFileAtomically(path, std::string(png.begin(), png.end()));
}

}  // namespace codiff::pipeline
