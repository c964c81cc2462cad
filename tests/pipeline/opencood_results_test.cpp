// OpenCOOD's conventions as ReadOpenCoodResults applies them: the loader's sample order over a
// split folder (string sort of agent folders, an RSU first moved last) and the corner order of
// boxes_to_corners_3d in CARLA's left-handed frame. The whole reader runs in
// tests/tools/opencood_cli_test.cpp on files written by an independent script.
#include "pipeline/opencood_results.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "sim/base/error.h"

namespace codiff::pipeline {
namespace {
namespace fs = std::filesystem;

void Touch(const std::string& path) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream(path) << "";
}

TEST(OpenCoodSamples, FollowTheLoadersOrder) {
  const std::string split = ::testing::TempDir() + "/opencood_samples_split";
  fs::remove_all(split);
  // Scenario "b": agents listed as strings, "-1" first, so moved last: "-2" is the ego (an RSU,
  // as OpenCOOD has it). Scenario "a" sorts first; "10" before "9"; its ego's stamps only.
  for (const char* agent : {"-1", "-2", "10", "2"}) Touch(split + "/b/" + agent + "/000007.yaml");
  Touch(split + "/b/-2/000003.yaml");
  Touch(split + "/a/10/000001.yaml");
  Touch(split + "/a/10/000000.yaml");
  Touch(split + "/a/10/000000_additional.yaml");
  Touch(split + "/a/10/000000.pcd");
  Touch(split + "/a/9/000005.yaml");
  Touch(split + "/a/data_protocol.yaml");
  const std::vector<OpenCoodSample> s = OpenCoodSamples(split);
  ASSERT_EQ(s.size(), 4u);
  EXPECT_EQ(s[0].Describe(), "sample 0 (a, ego 10, 000000)");
  EXPECT_EQ(s[1].Describe(), "sample 1 (a, ego 10, 000001)");
  EXPECT_EQ(s[2].Describe(), "sample 2 (b, ego -2, 000003)");
  EXPECT_EQ(s[3].Describe(), "sample 3 (b, ego -2, 000007)");

  fs::create_directories(split + "/c");
  try {
    OpenCoodSamples(split);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), split +
                                         "/c: no agent folders (OpenCOOD takes every folder of "
                                         "the split for a scenario)");
  }
  fs::create_directories(split + "/c/ego");
  EXPECT_THROW(OpenCoodSamples(split), Error);
  EXPECT_THROW(OpenCoodSamples(split + "/none"), Error);
}

TEST(OpenCoodCorners, AreBoxesToCorners3dInCarlasFrame) {
  // A box 4 m long, 2 m wide, 1.5 m high, ahead-left in codiff's frame, heading 30° left.
  const Box3d box{{10, 5, -1}, {4, 2, 1.5}, M_PI / 6};
  const auto c = OpenCoodCorners(box);
  // In OpenCOOD's frame: at (10, -5), heading -30°; corner 0 is front (+l/2) and -w/2.
  const double h = -M_PI / 6;
  EXPECT_NEAR(c[0].x(), 10 + 2 * std::cos(h) + 1 * std::sin(h), 1e-12);
  EXPECT_NEAR(c[0].y(), -5 + 2 * std::sin(h) - 1 * std::cos(h), 1e-12);
  EXPECT_NEAR(c[0].z(), -1.75, 1e-12);
  EXPECT_NEAR(c[6].z(), -0.25, 1e-12);
  std::vector<double> flat;
  for (const auto& p : c) flat.insert(flat.end(), {p.x(), p.y(), p.z()});
  const Box3d back = BoxFromOpenCoodCorners(flat.data(), "box");
  EXPECT_NEAR((back.center - box.center).norm(), 0, 1e-12);
  EXPECT_NEAR((back.size - box.size).norm(), 0, 1e-12);
  EXPECT_NEAR(back.yaw, box.yaw, 1e-12);

  // y negated without reordering: a box of the other handedness.
  std::vector<double> mirrored = flat;
  for (std::size_t i = 1; i < mirrored.size(); i += 3) mirrored[i] = -mirrored[i];
  EXPECT_THROW(BoxFromOpenCoodCorners(mirrored.data(), "box"), Error);
  // Top and bottom swapped.
  std::vector<double> upside = flat;
  for (int k = 0; k < 4; ++k) std::swap(upside[3 * k + 2], upside[3 * (k + 4) + 2]);
  try {
    BoxFromOpenCoodCorners(upside.data(), "f.npy: box 3");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(),
                 "f.npy: box 3: corners 4-7 lie below corners 0-3: expected boxes_to_corners_3d's "
                 "order (0-3 the bottom)");
  }
}

}  // namespace
}  // namespace codiff::pipeline
