#include "pipeline/line_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "sim/base/error.h"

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

}  // namespace

void WriteLinePlotPng(const std::string& path, const PlotLabels& labels,
                      const std::vector<double>& xs, const std::vector<PlotSeries>& series) {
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
  // The y axis in steps of 0.05 around the data.
  y_min = std::floor(y_min * 20 - 1) / 20, y_max = std::ceil(y_max * 20 + 1) / 20;
  const double x_min = *std::min_element(xs.begin(), xs.end());
  double x_max = *std::max_element(xs.begin(), xs.end());
  if (x_max == x_min) x_max = x_min + 1;
  const int width = 900, height = 560, left = 80, right = 200, top = 50, bottom = 70;
  cv::Mat image(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const auto px = [&](double x) {
    return left + static_cast<int>((x - x_min) / (x_max - x_min) * (width - left - right));
  };
  const auto py = [&](double y) {
    return height - bottom -
           static_cast<int>((y - y_min) / (y_max - y_min) * (height - top - bottom));
  };
  const cv::Scalar grey(200, 200, 200), black(0, 0, 0);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  for (double y = y_min; y <= y_max + 1e-9; y += 0.05) {
    cv::line(image, {left, py(y)}, {width - right, py(y)}, grey, 1);
    cv::putText(image, Number(std::round(y * 100) / 100), {10, py(y) + 5}, font, 0.45, black, 1,
                cv::LINE_AA);
  }
  for (const double x : xs) {
    cv::line(image, {px(x), top}, {px(x), height - bottom}, grey, 1);
    cv::putText(image, Number(x), {px(x) - 12, height - bottom + 20}, font, 0.45, black, 1,
                cv::LINE_AA);
  }
  cv::rectangle(image, {left, top}, {width - right, height - bottom}, black, 1);
  cv::putText(image, labels.title, {left, 30}, font, 0.65, black, 1, cv::LINE_AA);
  cv::putText(image, labels.x, {(left + width - right) / 2 - 40, height - 20}, font, 0.55, black, 1,
              cv::LINE_AA);
  cv::putText(image, labels.y, {10, top - 10}, font, 0.5, black, 1, cv::LINE_AA);
  for (std::size_t k = 0; k < series.size(); ++k) {
    const cv::Scalar colour = kColours[k % (sizeof(kColours) / sizeof(kColours[0]))];
    const PlotSeries& s = series[k];
    for (std::size_t i = 0; i < xs.size(); ++i) {
      if (!std::isfinite(s.y[i])) continue;
      const cv::Point p(px(xs[i]), py(s.y[i]));
      cv::circle(image, p, 4, colour, cv::FILLED, cv::LINE_AA);
      if (i + 1 < xs.size() && std::isfinite(s.y[i + 1])) {
        cv::line(image, p, {px(xs[i + 1]), py(s.y[i + 1])}, colour, 2, cv::LINE_AA);
      }
    }
    const int ly = top + 20 + 24 * static_cast<int>(k);
    cv::line(image, {width - right + 15, ly - 5}, {width - right + 45, ly - 5}, colour, 2,
             cv::LINE_AA);
    cv::putText(image, s.name, {width - right + 52, ly}, font, 0.5, black, 1, cv::LINE_AA);
  }
  if (!cv::imwrite(path, image)) throw MakeError(path, ": cannot write the PNG");
}

}  // namespace codiff::pipeline
