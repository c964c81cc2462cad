#include "pipeline/detector/anchors.h"

#include <algorithm>
#include <cmath>

#include "sim/sumo_convert.h"

namespace codiff::pipeline {

namespace {

struct Rect {
  double x0, y0, x1, y1;
};

Rect Standup(const Box3d& b) {
  const double c = std::abs(std::cos(b.yaw)), s = std::abs(std::sin(b.yaw));
  const double hx = 0.5 * (b.size.x() * c + b.size.y() * s);
  const double hy = 0.5 * (b.size.x() * s + b.size.y() * c);
  return {b.center.x() - hx, b.center.y() - hy, b.center.x() + hx, b.center.y() + hy};
}

double RectIou(const Rect& a, const Rect& b) {
  const double w = std::min(a.x1, b.x1) - std::max(a.x0, b.x0);
  const double h = std::min(a.y1, b.y1) - std::max(a.y0, b.y0);
  if (w <= 0 || h <= 0) return 0.0;
  const double inter = w * h;
  const double uni = (a.x1 - a.x0) * (a.y1 - a.y0) + (b.x1 - b.x0) * (b.y1 - b.y0) - inter;
  return uni > 0 ? inter / uni : 0.0;
}

double PositiveModulo(double v, double period) {
  const double r = std::fmod(v, period);
  return r < 0 ? r + period : r;
}

}  // namespace

double StandupIou(const Box3d& a, const Box3d& b) { return RectIou(Standup(a), Standup(b)); }

Anchors MakeAnchors(const DetectorConfig& config) {
  const int nx = config.head_nx(), ny = config.head_ny(), per = config.anchors_per_cell();
  const double cell = config.grid.pillar_size * DetectorConfig::kHeadStride;
  Anchors anchors;
  anchors.count = nx * ny * per;
  anchors.boxes.resize(anchors.count);
  const auto& s = config.anchors.size;
  for (int iy = 0; iy < ny; ++iy) {
    for (int ix = 0; ix < nx; ++ix) {
      for (int a = 0; a < per; ++a) {
        Box3d& b = anchors.boxes[(iy * nx + ix) * per + a];
        b.center = {config.grid.x_min + (ix + 0.5) * cell, config.grid.y_min + (iy + 0.5) * cell,
                    config.anchors.z};
        b.size = {s[0], s[1], s[2]};
        b.yaw = config.anchors.yaws[a] * M_PI / 180.0;
      }
    }
  }
  return anchors;
}

int DirectionBin(double yaw) {
  return PositiveModulo(yaw - kDirectionOffset, 2 * M_PI) < M_PI ? 0 : 1;
}

void EncodeBox(const Box3d& g, const Box3d& a, float* code) {
  const double diag = std::hypot(a.size.x(), a.size.y());
  code[0] = static_cast<float>((g.center.x() - a.center.x()) / diag);
  code[1] = static_cast<float>((g.center.y() - a.center.y()) / diag);
  code[2] = static_cast<float>((g.center.z() - a.center.z()) / a.size.z());
  code[3] = static_cast<float>(std::log(g.size.x() / a.size.x()));
  code[4] = static_cast<float>(std::log(g.size.y() / a.size.y()));
  code[5] = static_cast<float>(std::log(g.size.z() / a.size.z()));
  code[6] = static_cast<float>(sim::WrapAngle(g.yaw - a.yaw));
}

Box3d DecodeBox(const float* code, const Box3d& a, int direction) {
  const double diag = std::hypot(a.size.x(), a.size.y());
  Box3d b;
  b.center = {a.center.x() + code[0] * diag, a.center.y() + code[1] * diag,
              a.center.z() + code[2] * a.size.z()};
  // Clamp the log sizes so that an untrained head cannot produce inf boxes.
  auto size = [](double log_ratio, double base) {
    return base * std::exp(std::clamp(log_ratio, -4.0, 4.0));
  };
  b.size = {size(code[3], a.size.x()), size(code[4], a.size.y()), size(code[5], a.size.z())};
  const double folded = kDirectionOffset + PositiveModulo(a.yaw + code[6] - kDirectionOffset, M_PI);
  b.yaw = sim::WrapAngle(folded + (direction == 1 ? M_PI : 0.0));
  return b;
}

AnchorTargets AssignTargets(const DetectorConfig& config, const Anchors& anchors,
                            const std::vector<TrainingBox>& boxes) {
  const int nx = config.head_nx(), ny = config.head_ny(), per = config.anchors_per_cell();
  const double cell = config.grid.pillar_size * DetectorConfig::kHeadStride;
  const double pos = config.anchors.positive_iou, neg = config.anchors.negative_iou;
  AnchorTargets t;
  t.labels.assign(anchors.count, 0.f);
  t.regression.assign(static_cast<std::size_t>(anchors.count) * kBoxCode, 0.f);
  t.direction.assign(anchors.count, 0);
  std::vector<float> best_iou(anchors.count, 0.f);
  std::vector<int> best_box(anchors.count, -1);
  std::vector<std::pair<int, double>> forced(boxes.size(), {-1, 0.0});

  for (std::size_t g = 0; g < boxes.size(); ++g) {
    const bool target = boxes[g].points >= config.loss.min_points;
    const Rect r = Standup(boxes[g].box);
    // Anchors whose rectangle can overlap this box: centres within the anchor's half-length.
    const double reach = 0.5 * std::max(config.anchors.size[0], config.anchors.size[1]);
    const int ix0 = std::max(0, static_cast<int>((r.x0 - reach - config.grid.x_min) / cell));
    const int ix1 = std::min(nx - 1, static_cast<int>((r.x1 + reach - config.grid.x_min) / cell));
    const int iy0 = std::max(0, static_cast<int>((r.y0 - reach - config.grid.y_min) / cell));
    const int iy1 = std::min(ny - 1, static_cast<int>((r.y1 + reach - config.grid.y_min) / cell));
    for (int iy = iy0; iy <= iy1; ++iy) {
      for (int ix = ix0; ix <= ix1; ++ix) {
        for (int a = 0; a < per; ++a) {
          const int k = (iy * nx + ix) * per + a;
          const double iou = RectIou(r, Standup(anchors.boxes[k]));
          if (iou <= 0) continue;
          if (!target) {
            if (iou >= neg && t.labels[k] == 0.f) t.labels[k] = -1.f;
            continue;
          }
          if (iou > forced[g].second) forced[g] = {k, iou};
          if (iou > best_iou[k])
            best_iou[k] = static_cast<float>(iou), best_box[k] = static_cast<int>(g);
        }
      }
    }
  }
  for (int k = 0; k < anchors.count; ++k) {
    if (best_box[k] < 0) continue;
    if (best_iou[k] >= pos) {
      t.labels[k] = 1.f;
    } else if (best_iou[k] >= neg) {
      t.labels[k] = -1.f;
    }
  }
  for (std::size_t g = 0; g < boxes.size(); ++g) {
    if (forced[g].first >= 0) {
      t.labels[forced[g].first] = 1.f;
      best_box[forced[g].first] = static_cast<int>(g);
    }
  }
  for (int k = 0; k < anchors.count; ++k) {
    if (t.labels[k] != 1.f) continue;
    const Box3d& g = boxes[best_box[k]].box;
    EncodeBox(g, anchors.boxes[k], &t.regression[static_cast<std::size_t>(k) * kBoxCode]);
    t.direction[k] = DirectionBin(g.yaw);
    ++t.positives;
  }
  return t;
}

}  // namespace codiff::pipeline
