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
