// pcm_bench [--trials N]
// Speed of pose calibration for the load: 5 agents x 60 boxes, pose noise 0.4 m / 0.4°,
// detector-like box noise (0.1 m, 1°), one core. Prints ms per Calibrate() (one ego-frame) for
// PCM, CoAlign-style and RoCo-style, with ratios against the "none" pass-through and CoAlign-style
// measured in the same run, and the median error each reaches (so speed is not bought with
// accuracy). Scenes come from the calibration tests' generator.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <vector>

#include "tests/calib/synthetic_scene.h"

namespace calib = codiff::pipeline::calib;

int main(int argc, char** argv) {
  int trials = 50;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--trials")) trials = std::atoi(argv[i + 1]);
  }
  calib::testing::SceneOptions options;
  options.objects = 90;
  options.agents = 5;
  options.half_extent = 60.0;
  options.agent_spread = 15.0;
  options.range = 55.0;
  options.box_noise_m = 0.1;
  options.box_noise_deg = 1.0;
  options.pose_noise_m = 0.4;
  options.pose_noise_deg = 0.4;
  std::vector<calib::testing::SyntheticScene> scenes;
  double boxes = 0;
  for (int t = 0; t < trials; ++t) {
    options.seed = 1000 + static_cast<std::uint64_t>(t);
    scenes.push_back(calib::testing::MakeScene(options));
    for (const auto& m : scenes.back().messages) boxes += m.boxes.size();
  }
  std::printf("pcm_bench: %d scenes, 5 agents, %.1f boxes per agent on average, 1 thread\n", trials,
              boxes / (5.0 * trials));
  std::printf("%-8s %12s %12s %9s %9s %14s %14s\n", "aligner", "median ms", "p95 ms", "x none",
              "x coalign", "median err m", "median err deg");
  std::map<std::string, std::vector<double>> ms;
  std::map<std::string, std::vector<double>> err_m, err_deg;
  const calib::CalibrationConfig config;
  for (const char* name : {"none", "coalign", "roco", "pcm"}) {
    const auto aligner = calib::MakeAligner(name, config);
    for (const auto& scene : scenes) {
      const auto start = std::chrono::steady_clock::now();
      const calib::CalibrationResult result = aligner->Calibrate(scene.messages);
      ms[name].push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
              .count());
      for (int j = 1; j < 5; ++j) {
        const auto e = calib::testing::RelativeError(scene, result, j);
        err_m[name].push_back(e.metres);
        err_deg[name].push_back(e.degrees);
      }
    }
  }
  auto pct = [](std::vector<double> v, double q) {
    std::sort(v.begin(), v.end());
    return v[static_cast<std::size_t>(q * (v.size() - 1))];
  };
  for (const char* name : {"none", "coalign", "roco", "pcm"}) {
    std::printf("%-8s %12.3f %12.3f %9.1f %9.2f %14.4f %14.4f\n", name, pct(ms[name], 0.5),
                pct(ms[name], 0.95), pct(ms[name], 0.5) / pct(ms["none"], 0.5),
                pct(ms[name], 0.5) / pct(ms["coalign"], 0.5), pct(err_m[name], 0.5),
                pct(err_deg[name], 0.5));
  }
  return 0;
}
