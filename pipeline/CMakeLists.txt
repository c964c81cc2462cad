# codiff_pipeline: what consumes the sensor data — cooperative frames and messages, OPV2V-format
# datasets, ground truth and the evaluator; the subfolders hold the detector, pose calibration,
# feature fusion, the cooperative runner and a closed loop's tracker and planner (drive).
# codiff_boxes: BEV boxes and their exact rotated IoU, which calibration, fusion and evaluation
# share (codiff_calib links it without the sensor stack).
add_library(codiff_boxes bev_box.cpp)
codiff_target_defaults(codiff_boxes)
target_link_libraries(codiff_boxes PUBLIC Eigen3::Eigen)

add_library(codiff_pipeline
  evaluator.cpp
  frame_source.cpp
  frames.cpp
  ground_truth.cpp
  line_plot.cpp
  messages.cpp
  npy.cpp
  opencood_results.cpp
  opv2v.cpp
)
codiff_target_defaults(codiff_pipeline)
target_link_libraries(codiff_pipeline
  PUBLIC codiff_lidar codiff_boxes
  PRIVATE nlohmann_json::nlohmann_json yaml-cpp opencv_core opencv_imgproc opencv_imgcodecs)
target_include_directories(codiff_pipeline SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
add_subdirectory(cache)
add_subdirectory(calib)
add_subdirectory(detector)
add_subdirectory(cooperative)
add_subdirectory(fusion)
add_subdirectory(tcm)
add_subdirectory(run)
add_subdirectory(drive)
