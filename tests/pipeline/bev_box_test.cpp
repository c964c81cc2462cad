// BEV boxes: the exact rotated IoU against areas worked out by hand.
#include "pipeline/bev_box.h"

#include <gtest/gtest.h>

#include <cmath>

namespace codiff::pipeline {
namespace {

Box3d Square(double x, double y, double side, double yaw) {
  Box3d box;
  box.center = {x, y, 0.0};
  box.size = {side, side, 1.5};
  box.yaw = yaw;
  return box;
}

TEST(BevBox, IdenticalBoxesOverlapFullyAndDisjointOnesNotAtAll) {
  const Box3d car = Square(3.0, -2.0, 2.0, 0.7);
  EXPECT_NEAR(BevIou(car, car), 1.0, 1e-12);
  EXPECT_EQ(BevIou(car, Square(30.0, -2.0, 2.0, 0.7)), 0.0);
}

TEST(BevBox, ASquareTurned45DegreesAboutItsCentreCutsAnOctagon) {
  // Two unit squares about one centre, one turned by 45°: the intersection is a regular octagon
  // of area 2 (sqrt 2 - 1); union = 2 - intersection.
  const double octagon = 2.0 * (std::sqrt(2.0) - 1.0);
  const Box3d a = Square(0.0, 0.0, 1.0, 0.0);
  const Box3d b = Square(0.0, 0.0, 1.0, M_PI / 4.0);
  EXPECT_NEAR(BevIntersectionArea(a, b), octagon, 1e-12);
  EXPECT_NEAR(BevIou(a, b), octagon / (2.0 - octagon), 1e-12);
}

TEST(BevBox, HalfShiftedBoxesShareHalfTheirArea) {
  // 4 x 2 boxes, one moved by half its length along its heading: intersection 2 x 2 = 4 m²,
  // union 8 + 8 - 4 = 12 m², at any heading.
  for (const double yaw : {0.0, 0.3, -2.0}) {
    Box3d a = Square(1.0, 1.0, 1.0, yaw);
    a.size = {4.0, 2.0, 1.5};
    Box3d b = a;
    b.center += Eigen::Vector3d(2.0 * std::cos(yaw), 2.0 * std::sin(yaw), 0.0);
    EXPECT_NEAR(BevIntersectionArea(a, b), 4.0, 1e-9) << "yaw " << yaw;
    EXPECT_NEAR(BevIou(a, b), 4.0 / 12.0, 1e-9) << "yaw " << yaw;
  }
}

TEST(BevBox, ADegenerateBoxHasNoIou) {
  const Box3d flat = Square(0.0, 0.0, 0.0, 0.0);
  EXPECT_EQ(BevIou(flat, flat), 0.0);
}

}  // namespace
}  // namespace codiff::pipeline
