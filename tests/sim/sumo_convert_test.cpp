#include "sim/sumo_convert.h"

#include <gtest/gtest.h>

#include <cmath>

#include "sim/traffic.h"

namespace codiff::sim {
namespace {

constexpr double kEps = 1e-12;

TEST(YawFromCompassDegrees, CardinalDirections) {
  EXPECT_NEAR(YawFromCompassDegrees(0.0), M_PI / 2, kEps);           // north
  EXPECT_NEAR(YawFromCompassDegrees(90.0), 0.0, kEps);               // east
  EXPECT_NEAR(YawFromCompassDegrees(180.0), -M_PI / 2, kEps);        // south
  EXPECT_NEAR(std::fabs(YawFromCompassDegrees(270.0)), M_PI, kEps);  // west
  EXPECT_NEAR(YawFromCompassDegrees(45.0), M_PI / 4, kEps);          // north-east
  EXPECT_NEAR(YawFromCompassDegrees(315.0), 3 * M_PI / 4, kEps);     // north-west
}

TEST(YawFromCompassDegrees, WrapsIntoHalfOpenInterval) {
  EXPECT_NEAR(YawFromCompassDegrees(270.0), M_PI, kEps);  // +pi, not -pi
  EXPECT_NEAR(YawFromCompassDegrees(-90.0), M_PI, kEps);
  EXPECT_NEAR(YawFromCompassDegrees(450.0), 0.0, kEps);
  for (int k = -96; k <= 96; ++k) {
    const double a = 7.5 * k;
    const double yaw = YawFromCompassDegrees(a);
    EXPECT_GT(yaw, -M_PI);
    EXPECT_LE(yaw, M_PI);
  }
}

TEST(BoxCenterFromFrontBumper, HandComputed) {
  // A 5 m long, 1.5 m high car heading east with its front bumper at (10, 20) on the ground:
  // centre 2.5 m behind, i.e. (7.5, 20), raised by 0.75 m.
  const Eigen::Vector3d east = BoxCenterFromFrontBumper({10, 20, 0}, 0.0, 5.0, 1.5);
  EXPECT_NEAR(east.x(), 7.5, kEps);
  EXPECT_NEAR(east.y(), 20.0, kEps);
  EXPECT_NEAR(east.z(), 0.75, kEps);
  // Heading north-east (compass 45): back by 2.5 m along (1, 1)/sqrt(2).
  const double yaw = YawFromCompassDegrees(45.0);
  const Eigen::Vector3d ne = BoxCenterFromFrontBumper({0, 0, 2}, yaw, 5.0, 1.5);
  EXPECT_NEAR(ne.x(), -2.5 / std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(ne.y(), -2.5 / std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(ne.z(), 2.75, kEps);
}

TEST(ActorFromSumo, BusHeadingSouth) {
  SumoVehicleSample sample;
  sample.id = "bus7";
  sample.front_bumper = {100, 50, 0};
  sample.compass_degrees = 180.0;
  sample.speed = 10.0;
  SumoVehicleInfo info{"bus", 12.0, 2.5, 3.4};
  const Actor actor = ActorFromSumo(sample, info);
  EXPECT_EQ(actor.cls, ActorClass::kBus);
  EXPECT_NEAR(actor.center.x(), 100.0, 1e-9);
  EXPECT_NEAR(actor.center.y(), 56.0, 1e-9);  // the rear is north of the front
  EXPECT_NEAR(actor.center.z(), 1.7, 1e-12);
  EXPECT_NEAR(actor.yaw, -M_PI / 2, kEps);
  EXPECT_NEAR(actor.velocity.x(), 0.0, 1e-9);
  EXPECT_NEAR(actor.velocity.y(), -10.0, 1e-9);
  EXPECT_EQ(actor.size, Eigen::Vector3d(12.0, 2.5, 3.4));
}

TEST(ActorFromSumo, UnknownVClassIsAnError) {
  SumoVehicleSample sample;
  sample.id = "t1";
  try {
    ActorFromSumo(sample, {"rail", 50, 3, 4});
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("vClass 'rail'"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace codiff::sim
