# codiff_calib: the Pose Calibration Module (paper §3.2, PCM) — box star-graph matching, Kuhn–Munkres,
# an SE(2) agent–object pose graph on Ceres — and the comparison aligners (CoAlign-, RoCo-style).
find_package(Ceres REQUIRED)

add_library(codiff_calib
  aligner.cpp
  aligner_common.cpp
  box_graph.cpp
  coalign_aligner.cpp
  hungarian.cpp
  match_and_solve.cpp
  pcm_aligner.cpp
  pose_graph.cpp
  roco_aligner.cpp
)
codiff_target_defaults(codiff_calib)
target_link_libraries(codiff_calib
  PUBLIC codiff_pipeline Eigen3::Eigen Ceres::ceres)
