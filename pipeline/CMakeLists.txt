# codiff_pipeline: what consumes the sensor data — cooperative frames, OPV2V-format datasets,
# ground truth (and, to come: detector, pose calibration, fusion, evaluation).
add_library(codiff_pipeline
  bev_box.cpp
  evaluator.cpp
  frame_source.cpp
  frames.cpp
  ground_truth.cpp
  messages.cpp
  opv2v.cpp
)
codiff_target_defaults(codiff_pipeline)
target_link_libraries(codiff_pipeline
  PUBLIC codiff_lidar
  PRIVATE nlohmann_json::nlohmann_json yaml-cpp)
add_subdirectory(calib)
add_subdirectory(detector)
add_subdirectory(cooperative)
add_subdirectory(fusion)
