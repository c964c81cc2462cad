#pragma once
// Synthetic sweeps for unit tests: a ground lattice and cars, buses and motorcycles whose faces
// carry points, with their training boxes.

#include <cmath>

#include "pipeline/detector/detector.h"
#include "sim/base/random.h"

namespace codiff::pipeline {

// Ground points on a lattice and points on the sides and roofs of `cars` (z from the road).
inline DetectorSample SyntheticSample(std::uint64_t seed, int cars) {
  Rng rng(seed);
  DetectorSample s;
  auto add = [&s](double x, double y, double z, double i) {
    s.x.push_back(static_cast<float>(x)), s.y.push_back(static_cast<float>(y));
    s.z.push_back(static_cast<float>(z)), s.intensity.push_back(static_cast<float>(i));
  };
  for (double x = -12.6; x < 12.8; x += 0.35) {
    for (double y = -12.6; y < 12.8; y += 0.35) add(x, y, 0.0, 0.1);
  }
  // Cars, buses and motorcycles (SUMO's default sizes) at any heading; boxes may not overlap.
  const struct {
    sim::ActorClass cls;
    double l, w, h;
  } kinds[] = {{sim::ActorClass::kCar, 5.0, 1.8, 1.5},
               {sim::ActorClass::kBus, 12.0, 2.5, 3.4},
               {sim::ActorClass::kMotorcycle, 2.2, 0.9, 1.5}};
  for (int c = 0; c < cars; ++c) {
    TrainingBox b;
    const auto& kind = kinds[c % 3];
    b.cls = kind.cls;
    b.box.size = {kind.l, kind.w, kind.h};
    b.box.yaw = (2 * rng.Uniform() - 1) * M_PI;
    for (int attempt = 0; attempt < 100; ++attempt) {
      b.box.center = {-9 + 18 * rng.Uniform(), -9 + 18 * rng.Uniform(), 0.5 * kind.h};
      bool apart = true;
      for (const TrainingBox& other : s.boxes) {
        apart = apart && (other.box.center - b.box.center).head<2>().norm() >
                             0.5 * (other.box.size.x() + b.box.size.x()) + 0.5;
      }
      if (apart) break;
    }
    b.points = 300;
    const double cy = std::cos(b.box.yaw), sy = std::sin(b.box.yaw);
    for (int k = 0; k < b.points; ++k) {
      double u = rng.Uniform() - 0.5, v = rng.Uniform() - 0.5, w = rng.Uniform();
      const int face = static_cast<int>(rng.Uniform() * 3);  // side, end, roof
      if (face == 0) v = v < 0 ? -0.5 : 0.5;
      if (face == 1) u = u < 0 ? -0.5 : 0.5;
      if (face == 2) w = 1.0;
      const double lx = u * b.box.size.x(), ly = v * b.box.size.y();
      add(b.box.center.x() + cy * lx - sy * ly, b.box.center.y() + sy * lx + cy * ly,
          w * b.box.size.z(), 0.6);
    }
    s.boxes.push_back(b);
  }
  return s;
}

// A cooperative training sample of the scene of SyntheticSample(seed): the ego keeps its points
// with y < 0; one sender at (3, 2) m and 0.4 rad in the ego's G sees every point, in its own G,
// and its truth (DetectorSample::Sender::truth) is the same sweep and pose.
inline DetectorSample SyntheticCooperativeSample(std::uint64_t seed) {
  const DetectorSample scene = SyntheticSample(seed, 4);
  DetectorSample ego;
  ego.boxes = scene.boxes;
  DetectorSample::Sender sender;
  sender.x_m = 3.0, sender.y_m = 2.0, sender.yaw = 0.4;
  const double c = std::cos(sender.yaw), s = std::sin(sender.yaw);
  for (std::size_t i = 0; i < scene.x.size(); ++i) {
    const double dx = scene.x[i] - sender.x_m, dy = scene.y[i] - sender.y_m;
    sender.x.push_back(static_cast<float>(c * dx + s * dy));
    sender.y.push_back(static_cast<float>(-s * dx + c * dy));
    sender.z.push_back(scene.z[i]), sender.intensity.push_back(scene.intensity[i]);
    if (scene.y[i] >= 0) continue;
    ego.x.push_back(scene.x[i]), ego.y.push_back(scene.y[i]);
    ego.z.push_back(scene.z[i]), ego.intensity.push_back(scene.intensity[i]);
  }
  DetectorSample::Sender::Truth& t = sender.truth;
  t.x = sender.x, t.y = sender.y, t.z = sender.z, t.intensity = sender.intensity;
  t.x_m = sender.x_m, t.y_m = sender.y_m, t.yaw = sender.yaw;
  ego.senders.push_back(std::move(sender));
  return ego;
}

}  // namespace codiff::pipeline
