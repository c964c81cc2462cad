// Box encoding, direction bins, target assignment and rotated NMS.
#include "pipeline/detector/anchors.h"

#include <gtest/gtest.h>

#include <cmath>

#include "pipeline/detector/nms.h"

namespace codiff::pipeline {
namespace {

Box3d MakeBox(double x, double y, double l, double w, double yaw) {
  Box3d b;
  b.center = {x, y, 0.8};
  b.size = {l, w, 1.5};
  b.yaw = yaw;
  return b;
}

TEST(Anchors, EncodeDecodeRoundTripsEveryHeading) {
  const Box3d anchor = MakeBox(10.4, -3.2, 3.9, 1.6, 0.0);
  for (double yaw = -3.1; yaw < 3.15; yaw += 0.1) {
    const Box3d g = MakeBox(11.0, -2.5, 4.6, 1.9, yaw);
    float code[kBoxCode];
    EncodeBox(g, anchor, code);
    const Box3d d = DecodeBox(code, anchor, DirectionBin(g.yaw));
    EXPECT_NEAR((d.center - g.center).norm(), 0.0, 1e-5);
    EXPECT_NEAR((d.size - g.size).norm(), 0.0, 1e-5);
    EXPECT_NEAR(std::remainder(d.yaw - g.yaw, 2 * M_PI), 0.0, 1e-5) << yaw;
  }
}

TEST(Anchors, DecodingFoldsTheHeadingIntoTheChosenHalfTurn) {
  // Bin 0 holds headings in [π/4, 5π/4), bin 1 the rest: a regressed heading of 0 or π (the
  // same modulo π) decodes to π in bin 0 and to 0 in bin 1.
  const Box3d anchor = MakeBox(0, 0, 3.9, 1.6, 0.0);
  for (const float residual : {0.0f, static_cast<float>(M_PI)}) {
    const float code[kBoxCode] = {0, 0, 0, 0, 0, 0, residual};
    EXPECT_NEAR(std::abs(DecodeBox(code, anchor, 0).yaw), M_PI, 1e-6);
    EXPECT_NEAR(DecodeBox(code, anchor, 1).yaw, 0.0, 1e-6);
  }
  EXPECT_EQ(DirectionBin(0.0), 1);
  EXPECT_EQ(DirectionBin(M_PI), 0);
  EXPECT_EQ(DirectionBin(M_PI / 2), 0);
  EXPECT_EQ(DirectionBin(-M_PI / 2), 1);
}

TEST(Anchors, StandupIouOfRotatedBoxUsesItsEnclosingRectangle) {
  // A 4 x 2 box turned by 90 degrees encloses 2 x 4: IoU with the unrotated one = 4 / 12.
  EXPECT_NEAR(StandupIou(MakeBox(0, 0, 4, 2, 0), MakeBox(0, 0, 4, 2, M_PI / 2)), 4.0 / 12.0, 1e-9);
  EXPECT_NEAR(StandupIou(MakeBox(0, 0, 4, 2, 0), MakeBox(1, 0, 4, 2, 0)), 6.0 / 10.0, 1e-9);
}

TEST(Anchors, AssignmentMarksPositivesNegativesAndIgnoredRegions) {
  DetectorConfig c;
  c.grid.x_min = c.grid.y_min = -12.8;
  c.grid.x_max = c.grid.y_max = 12.8;
  const Anchors anchors = MakeAnchors(c);
  ASSERT_EQ(anchors.count, 32 * 32 * 2);
  // A car on an anchor centre (cell 20, 16 at 0.8 m) and a barely seen one elsewhere.
  TrainingBox seen{MakeBox(-12.8 + 20.5 * 0.8, -12.8 + 16.5 * 0.8, 3.9, 1.6, 0.02), 50};
  TrainingBox faint{MakeBox(-6.0, -6.0, 3.9, 1.6, 0.0), 2};
  const AnchorTargets t = AssignTargets(c, anchors, {seen, faint});
  const int exact = (16 * 32 + 20) * 2;  // yaw 0 anchor under the car
  EXPECT_EQ(t.labels[exact], 1.f);
  EXPECT_EQ(t.direction[exact], DirectionBin(0.02));
  EXPECT_NEAR(t.regression[exact * kBoxCode + 6], 0.02, 1e-6);
  EXPECT_EQ(t.labels[exact + 1], 0.f);  // the 90 degree anchor: IoU 1.6²/(2·6.24 − 2.56) < 0.45
  int ignored = 0, positives = 0;
  for (int k = 0; k < anchors.count; ++k) {
    ignored += t.labels[k] == -1.f;
    positives += t.labels[k] == 1.f;
  }
  EXPECT_EQ(positives, t.positives);
  EXPECT_GE(t.positives, 1);
  EXPECT_GE(ignored, 1);  // around the faint car
  const int faint_cell =
      (static_cast<int>((-6.0 + 12.8) / 0.8) * 32 + static_cast<int>((-6.0 + 12.8) / 0.8)) * 2;
  EXPECT_NE(t.labels[faint_cell], 1.f);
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
