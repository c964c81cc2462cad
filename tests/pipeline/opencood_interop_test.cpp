// Interoperability of codiff's OPV2V files with OpenCOOD-family loaders.
//
// A dataset is simulated on a network whose roads run at many headings (a spider web: sign errors
// in y or yaw would not hide behind axis-aligned roads), written by codiff, and read back with an
// independent re-implementation of the conventions OpenCOOD documents and uses — never with
// codiff's own reader, which could undo its writer's mistakes:
//   x_to_world([x, y, z, roll, yaw, pitch] in degrees)  -> 4x4 pose in CARLA's left-handed world
//   x1_to_x2(x1, x2) = x_to_world(x2)^-1 * x_to_world(x1)
//   a labelled vehicle's box: object pose [location + center, angle], corners at ±extent
//   (box_utils.project_world_objects / create_bbx); PCD points are taken as they are.
// Required: the points codiff labelled with actor u fall inside u's box in their own agent's
// frame, every labelled box holds points, and boxes two agents both list hold the other agent's
// points after x1_to_x2 into that agent's frame.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "lidar/lidar_world.h"
#include "pipeline/frames.h"
#include "pipeline/opv2v.h"
#include "sim/traffic.h"

namespace {
namespace fs = std::filesystem;
using Eigen::Matrix4d;
using Eigen::Vector4d;

// --- OpenCOOD's formulas, written from their definitions -------------------------------------

Matrix4d XToWorld(const std::vector<double>& pose) {
  const double rad = M_PI / 180.0;
  const double cy = std::cos(pose[4] * rad), sy = std::sin(pose[4] * rad);
  const double cr = std::cos(pose[3] * rad), sr = std::sin(pose[3] * rad);
  const double cp = std::cos(pose[5] * rad), sp = std::sin(pose[5] * rad);
  Matrix4d m = Matrix4d::Identity();
  m(0, 3) = pose[0];
  m(1, 3) = pose[1];
  m(2, 3) = pose[2];
  m(0, 0) = cp * cy;
  m(0, 1) = cy * sp * sr - sy * cr;
  m(0, 2) = -cy * sp * cr - sy * sr;
  m(1, 0) = sy * cp;
  m(1, 1) = sy * sp * sr + cy * cr;
  m(1, 2) = -sy * sp * cr + cy * sr;
  m(2, 0) = sp;
  m(2, 1) = -cp * sr;
  m(2, 2) = cp * cr;
  return m;
}

Matrix4d X1ToX2(const std::vector<double>& x1, const std::vector<double>& x2) {
  return XToWorld(x2).inverse() * XToWorld(x1);
}

struct LabelledBox {
  std::vector<double> pose;  // location + center, angle: OpenCOOD's object pose
  Eigen::Vector3d extent;    // half sizes
};

struct AgentFiles {
  std::vector<double> lidar_pose;
  std::map<int, LabelledBox> vehicles;
  std::vector<Eigen::Vector3d> points;  // as the PCD holds them
  std::vector<std::int32_t> labels;     // codiff's side file: actor uid per point
};

std::vector<double> Numbers(const YAML::Node& node) {
  std::vector<double> out;
  for (const auto& v : node) out.push_back(v.as<double>());
  return out;
}

// An ASCII "x y z rgb" PCD, as OPV2V ships it.
std::vector<Eigen::Vector3d> ReadAsciiPcd(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line) && line.rfind("DATA", 0) != 0) {
  }
  EXPECT_EQ(line, "DATA ascii") << path;
  std::vector<Eigen::Vector3d> points;
  double x = 0, y = 0, z = 0, rgb = 0;
  while (in >> x >> y >> z >> rgb) points.emplace_back(x, y, z);
  return points;
}

std::vector<std::int32_t> ReadLabels(const std::string& path, std::size_t n) {
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(bytes.size(), 12 + 10 * n) << path;
  std::vector<std::int32_t> labels(n);
  std::memcpy(labels.data(), bytes.data() + 12 + 6 * n, 4 * n);
  return labels;
}

AgentFiles ReadAgent(const std::string& dir, const std::string& stamp) {
  AgentFiles a;
  const YAML::Node yaml = YAML::LoadFile(dir + "/" + stamp + ".yaml");
  a.lidar_pose = Numbers(yaml["lidar_pose"]);
  for (const auto& entry : yaml["vehicles"]) {
    const std::vector<double> location = Numbers(entry.second["location"]);
    const std::vector<double> center = Numbers(entry.second["center"]);
    const std::vector<double> angle = Numbers(entry.second["angle"]);
    const std::vector<double> extent = Numbers(entry.second["extent"]);
    a.vehicles[entry.first.as<int>()] = {{location[0] + center[0], location[1] + center[1],
                                          location[2] + center[2], angle[0], angle[1], angle[2]},
                                         {extent[0], extent[1], extent[2]}};
  }
  a.points = ReadAsciiPcd(dir + "/" + stamp + ".pcd");
  a.labels = ReadLabels(dir + "/" + stamp + "_points.bin", a.points.size());
  return a;
}

// A labelled box brought into a lidar frame by x1_to_x2(object pose, lidar pose): whether a point
// of that frame lies in it, grown by `margin` m on every side.
class BoxInLidar {
 public:
  BoxInLidar(const LabelledBox& box, const std::vector<double>& lidar_pose)
      : lidar_to_object_(X1ToX2(box.pose, lidar_pose).inverse()), extent_(box.extent) {}
  bool Contains(const Eigen::Vector3d& point, double margin) const {
    const Vector4d local = lidar_to_object_ * Vector4d(point.x(), point.y(), point.z(), 1);
    return (local.head<3>().cwiseAbs() - extent_).maxCoeff() <= margin;
  }

 private:
  Matrix4d lidar_to_object_;
  Eigen::Vector3d extent_;
};

// --- The test ---------------------------------------------------------------------------------

TEST(OpenCoodInterop, LabelledPointsLieInTheirBoxesInEveryAgentsFrame) {
  codiff::sim::Scenario scenario =
      codiff::sim::LoadScenario(std::string(CODIFF_SOURCE_DIR) + "/scenarios/spider.yaml");
  const std::string root = testing::TempDir() + "/opencood_interop";
  fs::remove_all(root);
  codiff::pipeline::Opv2vWriter writer(root, "test", scenario, {});
  codiff::sim::Traffic traffic(scenario);
  codiff::lidar::LidarWorld lidar(scenario, traffic.roads(), traffic.seed());
  constexpr int kFrames = 3;
  std::vector<int> ids;
  std::set<int> heading_bins;  // 30° bins of the vehicles' headings in the world
  for (int i = 0; i < kFrames; ++i) {
    const codiff::sim::WorldState& world = traffic.Step();
    lidar.Update(world);
    std::vector<codiff::lidar::PointCloud> clouds;
    ids.clear();
    for (const codiff::sim::Agent& agent : world.agents) {
      clouds.push_back(lidar.Scan(world, agent));
      ids.push_back(agent.id);
    }
    for (const codiff::sim::Actor& actor : world.actors) {
      heading_bins.insert(static_cast<int>(std::floor((actor.yaw + M_PI) / (M_PI / 6))));
    }
    writer.Write(codiff::pipeline::MakeFrame(world, std::move(clouds)));
  }
  ASSERT_GE(ids.size(), 2u);
  ASSERT_GE(heading_bins.size(), 8u) << "the network should give vehicles many headings";

  std::int64_t labelled = 0, labelled_inside = 0, boxes = 0, boxes_with_points = 0;
  std::int64_t shared = 0, shared_with_points = 0;
  std::vector<std::string> stamps;  // frames are named by tick
  const std::string ego_dir = writer.scenario_dir() + "/" + std::to_string(ids[0]);
  for (const auto& entry : fs::directory_iterator(ego_dir)) {
    if (entry.path().extension() == ".yaml") stamps.push_back(entry.path().stem().string());
  }
  ASSERT_EQ(stamps.size(), static_cast<std::size_t>(kFrames));
  for (const std::string& stamp : stamps) {
    std::map<int, AgentFiles> agents;
    for (const int id : ids) {
      agents[id] = ReadAgent(writer.scenario_dir() + "/" + std::to_string(id), stamp);
    }
    for (const auto& [id, a] : agents) {
      // Own frame: each labelled vehicle holds points, and the points labelled with it lie in it.
      for (const auto& [uid, box] : a.vehicles) {
        ++boxes;
        const BoxInLidar in_own_frame(box, a.lidar_pose);
        bool any = false;
        for (std::size_t i = 0; i < a.points.size(); ++i) {
          const bool inside = in_own_frame.Contains(a.points[i], 0.1);
          any = any || inside;
          if (a.labels[i] == uid) {
            ++labelled;
            labelled_inside += inside;
          }
        }
        boxes_with_points += any;
      }
      // Other agents' frames: a box both list holds the other agent's points.
      for (const auto& [other_id, b] : agents) {
        if (other_id == id) continue;
        for (const auto& [uid, box] : a.vehicles) {
          if (b.vehicles.count(uid) == 0) continue;
          ++shared;
          const BoxInLidar in_other_frame(box, b.lidar_pose);
          bool any = false;
          for (const Eigen::Vector3d& p : b.points) {
            if (in_other_frame.Contains(p, 0.1)) {
              any = true;
              break;
            }
          }
          shared_with_points += any;
        }
      }
    }
  }
  std::printf(
      "labelled points inside their box %lld / %lld, boxes holding points %lld / %lld, "
      "shared boxes holding the other agent's points %lld / %lld\n",
      static_cast<long long>(labelled_inside), static_cast<long long>(labelled),
      static_cast<long long>(boxes_with_points), static_cast<long long>(boxes),
      static_cast<long long>(shared_with_points), static_cast<long long>(shared));
  ASSERT_GT(boxes, 20);
  ASSERT_GT(shared, 10);
  EXPECT_GE(static_cast<double>(labelled_inside) / labelled, 0.99)
      << labelled_inside << " of " << labelled << " labelled points inside their box";
  EXPECT_EQ(boxes_with_points, boxes) << "labelled boxes without points of their own agent";
  EXPECT_GE(static_cast<double>(shared_with_points) / shared, 0.95)
      << shared_with_points << " of " << shared << " shared boxes hold the other agent's points";
}

}  // namespace
