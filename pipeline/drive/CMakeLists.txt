# codiff_drive: the perception-to-control core of a closed loop — a constant-velocity
# multi-object tracker in the world frame (tracker.h) and an IDM planner with yielding at
# conflict points and emergency braking (planner.h) on the ego's path ahead (path.h). Pure math:
# Eigen, the basics and the Kuhn–Munkres of pose calibration; no SUMO, Embree or torch.
add_library(codiff_drive
  path.cpp
  planner.cpp
  tracker.cpp
)
codiff_target_defaults(codiff_drive)
target_link_libraries(codiff_drive PUBLIC Eigen3::Eigen codiff_base PRIVATE codiff_calib)

# codiff_drive_loop: one closed-loop episode (episode.h) — a scene's traffic and LiDAR, a
# perception source (an oracle or the cooperative runner), the tracker and the planner driving
# the ego through libsumo — the report over episodes (report.h) and drive sweeps' jobs
# (drive_sweep.h).
add_library(codiff_drive_loop
  episode.cpp
  drive_study.cpp
  drive_sweep.cpp
  report.cpp
  video.cpp
)
codiff_target_defaults(codiff_drive_loop)
target_link_libraries(codiff_drive_loop PUBLIC codiff_drive codiff_run codiff_pipeline codiff_sim)
target_link_libraries(codiff_drive_loop PRIVATE nlohmann_json::nlohmann_json)
target_link_libraries(codiff_drive_loop PRIVATE codiff_lidar opencv_core opencv_imgcodecs opencv_videoio)
target_include_directories(codiff_drive_loop SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
