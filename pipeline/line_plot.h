#pragma once
// A line chart as a PNG, for results a person would rather look at than read (AP against delay):
//
//   WriteLinePlotPng("delay.png", {"AP@0.5 vs delay", "delay (ms)", "AP@0.5"}, {0, 100, 200},
//                    {{"late", {0.7, 0.5, 0.4}}, {"codiff", {0.7, 0.66, 0.6}}});

#include <string>
#include <vector>

namespace codiff::pipeline {

struct PlotLabels {
  std::string title, x, y;
};

struct PlotSeries {
  std::string name;
  std::vector<double> y;  ///< one per x; NaN leaves a gap
};

/// @throws codiff::Error if a series' length differs from xs', or the file cannot be written.
void WriteLinePlotPng(const std::string& path, const PlotLabels& labels,
                      const std::vector<double>& xs, const std::vector<PlotSeries>& series);

}  // namespace codiff::pipeline
