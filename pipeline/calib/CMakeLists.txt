# codiff_calib: the Pose Calibration Module (paper §3.2, PCM) — box star-graph matching, Kuhn–Munkres,
# an SE(2) agent–object pose graph on Ceres — and the comparison aligners (CoAlign-, RoCo-style).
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
# Only what it includes: the BEV boxes, the world's pose type and the basics; Ceres stays inside
# pose_graph.cpp. tests/link_check.sh checks that no SUMO, Embree or torch comes along.
target_link_libraries(codiff_calib
  PUBLIC codiff_boxes codiff_world codiff_base
  PRIVATE Ceres::ceres)
