# codiff_lidar: the Embree ray-cast LiDAR (world geometry, sensor models, scanning, PCD, BEV).
# The only module that sees Embree.
add_library(codiff_lidar
  actor_meshes.cpp
  bev_image.cpp
  lidar_world.cpp
  materials.cpp
  mesh.cpp
  pcd_io.cpp
  point_cloud.cpp
  scanner.cpp
  scene.cpp
  sensor_model.cpp
  world_builder.cpp
)
codiff_target_defaults(codiff_lidar)
target_link_libraries(codiff_lidar
  PUBLIC codiff_sim embree
  PRIVATE TBB::tbb opencv_core opencv_imgproc opencv_imgcodecs)
target_include_directories(codiff_lidar SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
