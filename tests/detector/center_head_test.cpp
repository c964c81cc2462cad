// The centre head's box code, Gaussian radius and heatmap targets, and rotated NMS.
#include "pipeline/detector/center_head.h"

#include <gtest/gtest.h>

#include <cmath>

#include "pipeline/detector/nms.h"
#include "sim/base/error.h"

namespace codiff::pipeline {
namespace {

Box3d MakeBox(double x, double y, double l, double w, double yaw) {
  Box3d b;
  b.center = {x, y, 0.8};
  b.size = {l, w, 1.5};
  b.yaw = yaw;
  return b;
}

DetectorConfig SmallGrid() {
  DetectorConfig c;
  c.grid.x_min = c.grid.y_min = -12.8;
  c.grid.x_max = c.grid.y_max = 12.8;
  c.grid.max_pillars = 4096;
  return c;  // 32 x 32 head cells of 0.8 m
}

TEST(CenterHead, EncodeDecodeRoundTripsEveryClassAndHeadingIncludingTheWrap) {
  const DetectorConfig c = SmallGrid();
  // SUMO's default dimensions of each class (l, w).
  const double sizes[][2] = {{5.0, 1.8},  {6.5, 2.16}, {7.1, 2.4},
                             {12.0, 2.5}, {2.2, 0.9},  {1.6, 0.65}};
  for (const auto& size : sizes) {
    for (double yaw : {-M_PI, -M_PI + 1e-6, -3.0, -1.5708, -0.3, 0.0, 0.7, 1.5708, 3.1, M_PI}) {
      const Box3d g = MakeBox(3.37, -5.91, size[0], size[1], yaw);
      int ix = 0, iy = 0;
      ASSERT_TRUE(HeadCell(c, g.center.x(), g.center.y(), &ix, &iy));
      float code[kBoxCode];
      EncodeBox(c, g, ix, iy, code);
      EXPECT_LE(std::abs(code[0]), 0.5f);  // an offset within the cell
      EXPECT_LE(std::abs(code[1]), 0.5f);
      const Box3d d = DecodeBox(c, code, ix, iy);
      EXPECT_NEAR((d.center - g.center).norm(), 0.0, 1e-5);
      EXPECT_NEAR((d.size - g.size).norm(), 0.0, 1e-5);
      // Full circle: the decoded heading equals the truth modulo 2π, not modulo π.
      EXPECT_NEAR(std::remainder(d.yaw - g.yaw, 2 * M_PI), 0.0, 1e-5) << yaw;
      EXPECT_GT(d.yaw, -M_PI - 1e-12);
      EXPECT_LE(d.yaw, M_PI);
    }
  }
}

TEST(CenterHead, GaussianRadiusKeepsTheShiftedBoxAtTheOverlap) {
  for (const double o : {0.1, 0.5, 0.7}) {
    for (const auto& lw : {std::pair{6.25, 2.25}, std::pair{15.0, 3.1}, std::pair{2.0, 2.0}}) {
      const double l = lw.first, w = lw.second, r = GaussianRadius(l, w, o);
      const double inter = (l - r) * (w - r);
      EXPECT_NEAR(inter / (2 * l * w - inter), o, 1e-9) << l << " x " << w << " at " << o;
      EXPECT_GT(r, 0.0);
      EXPECT_LT(r, std::min(l, w));
    }
  }
}

TEST(CenterHead, TargetsPutOnePeakPerBoxInItsGroupAndIgnoreFaintBoxes) {
  const DetectorConfig c = SmallGrid();
  const int nx = c.head_nx(), ny = c.head_ny();
  ASSERT_EQ(nx, 32);
  // A car at the centre of cell (20, 16), a bus in cell (5, 25), a motorcycle with 2 points.
  const TrainingBox car{MakeBox(-12.8 + 20.5 * 0.8, -12.8 + 16.5 * 0.8, 5.0, 1.8, 0.4), 50,
                        sim::ActorClass::kCar};
  const TrainingBox bus{MakeBox(-12.8 + 5.3 * 0.8, -12.8 + 25.6 * 0.8, 12.0, 2.5, 2.0), 400,
                        sim::ActorClass::kBus};
  const TrainingBox faint{MakeBox(-6.0, -6.0, 2.2, 0.9, 0.0), 2, sim::ActorClass::kMotorcycle};
  const HeadTargets t = BuildTargets(c, {car, bus, faint});
  ASSERT_EQ(t.objects, 2);
  // Centres first, then the 3 x 3 neighbourhoods (the bus's cell (5, 25) is inside the grid).
  ASSERT_EQ(t.index.size(), 2u * 9u);
  ASSERT_EQ(t.code.size(), t.index.size() * kBoxCode);
  const std::size_t cells = static_cast<std::size_t>(nx) * ny;
  EXPECT_EQ(t.index[0], 16 * nx + 20);
  EXPECT_EQ(t.index[1], 25 * nx + 5);
  EXPECT_EQ(t.heatmap[0 * cells + t.index[0]], 1.0f);  // the car in group 0 (car+van)
  EXPECT_EQ(t.heatmap[1 * cells + t.index[1]], 1.0f);  // the bus in group 1 (truck+bus)
  EXPECT_EQ(t.heatmap[1 * cells + t.index[0]], 0.0f);
  // Exactly one peak per object; the Gaussian falls off around it: exp(-1 / 2σ²), σ = 5/6.
  int peaks = 0;
  for (float v : t.heatmap) peaks += v == 1.0f;
  EXPECT_EQ(peaks, 2);
  EXPECT_NEAR(t.heatmap[t.index[0] + 1], std::exp(-1.0 / (2 * 25.0 / 36.0)), 1e-6);
  // The faint box teaches nothing: no peak, and its disc is not background.
  int fx = 0, fy = 0;
  ASSERT_TRUE(HeadCell(c, -6.0, -6.0, &fx, &fy));
  const std::size_t faint_cell = static_cast<std::size_t>(fy) * nx + fx;
  EXPECT_EQ(t.care[faint_cell], 0.0f);
  EXPECT_EQ(t.heatmap[2 * cells + faint_cell], 0.0f);
  EXPECT_EQ(t.care[t.index[0]], 1.0f);
  // The bus's code decodes back to the bus.
  const Box3d decoded = DecodeBox(c, &t.code[kBoxCode], 5, 25);
  EXPECT_NEAR((decoded.center - bus.box.center).norm(), 0.0, 1e-5);
  EXPECT_NEAR(decoded.yaw, 2.0, 1e-6);
  // Every neighbour cell decodes the same box from its own offset.
  for (std::size_t k = 2; k < t.index.size(); ++k) {
    const int ix = static_cast<int>(t.index[k] % nx), iy = static_cast<int>(t.index[k] / nx);
    const Box3d n = DecodeBox(c, &t.code[k * kBoxCode], ix, iy);
    const bool near_car = std::abs(ix - 20) <= 1 && std::abs(iy - 16) <= 1;
    EXPECT_NEAR((n.center - (near_car ? car : bus).box.center).norm(), 0.0, 1e-5) << k;
  }
}

TEST(CenterHead, AClassInNoGroupIsAnErrorNamingTheClass) {
  DetectorConfig c = SmallGrid();
  c.head.groups = {"car+van+truck+bus", "motorcycle"};
  c.Validate("two-groups.yaml");
  const TrainingBox bicycle{MakeBox(0, 0, 1.6, 0.65, 0.0), 40, sim::ActorClass::kBicycle};
  try {
    BuildTargets(c, {bicycle});
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("class 'bicycle' is in no class group"), std::string::npos)
        << e.what();
  }
}

TEST(Nms, KeepsTheBestOfOverlappingBoxesAndSeparateOnes) {
  const std::vector<Box3d> boxes{MakeBox(0, 0, 4, 2, 0), MakeBox(0.2, 0, 4, 2, 0.05),
                                 MakeBox(10, 0, 4, 2, 0), MakeBox(0, 1.9, 4, 2, 0)};
  const std::vector<float> scores{0.6f, 0.9f, 0.5f, 0.7f};
  // Box 3 overlaps box 1 by a sliver (IoU ~ 0.02): kept at 0.15, dropped at 0.01.
  EXPECT_EQ(RotatedNms(boxes, scores, 0.15), (std::vector<int>{1, 3, 2}));
  EXPECT_EQ(RotatedNms(boxes, scores, 0.01), (std::vector<int>{1, 2}));
  EXPECT_EQ(RotatedNms(boxes, scores, 0.15, 2), (std::vector<int>{1, 3}));
  EXPECT_TRUE(RotatedNms({}, {}, 0.5).empty());
}

}  // namespace
}  // namespace codiff::pipeline
