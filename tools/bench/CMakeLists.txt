# Benchmark programs (not tests): each prints ratios measured in one run.
add_executable(sumo_bench sumo_bench.cpp)
codiff_target_defaults(sumo_bench)
target_link_libraries(sumo_bench PRIVATE codiff_sim)
target_compile_definitions(sumo_bench PRIVATE CODIFF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set_target_properties(sumo_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

add_executable(lidar_bench lidar_bench.cpp)
codiff_target_defaults(lidar_bench)
target_link_libraries(lidar_bench PRIVATE codiff_lidar TBB::tbb CLI11::CLI11)
target_compile_definitions(lidar_bench PRIVATE CODIFF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set_target_properties(lidar_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

add_executable(detector_bench detector_bench.cpp)
codiff_target_defaults(detector_bench)
target_link_libraries(detector_bench PRIVATE codiff_detector CLI11::CLI11)
target_compile_definitions(detector_bench PRIVATE CODIFF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set_target_properties(detector_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

add_executable(pcm_bench pcm_bench.cpp)
codiff_target_defaults(pcm_bench)
target_link_libraries(pcm_bench PRIVATE codiff_calib)
set_target_properties(pcm_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

add_executable(fusion_bench fusion_bench.cpp)
codiff_target_defaults(fusion_bench)
target_link_libraries(fusion_bench PRIVATE codiff_cooperative codiff_fusion codiff_shipped CLI11::CLI11)
set_target_properties(fusion_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

add_executable(viewpoint_bench viewpoint_bench.cpp)
codiff_target_defaults(viewpoint_bench)
target_link_libraries(viewpoint_bench PRIVATE codiff_cooperative codiff_fusion codiff_shipped CLI11::CLI11)
set_target_properties(viewpoint_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

add_executable(tcm_bench tcm_bench.cpp)
codiff_target_defaults(tcm_bench)
target_link_libraries(tcm_bench PRIVATE codiff_run codiff_cooperative codiff_fusion codiff_shipped CLI11::CLI11 nlohmann_json::nlohmann_json)
set_target_properties(tcm_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

add_executable(stream_bench stream_bench.cpp)
codiff_target_defaults(stream_bench)
target_link_libraries(stream_bench PRIVATE codiff_pipeline CLI11::CLI11)
set_target_properties(stream_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

# `cmake --build build --target benches`: every benchmark program (not in the default build).
add_custom_target(benches DEPENDS sumo_bench lidar_bench detector_bench pcm_bench fusion_bench
                                  viewpoint_bench tcm_bench stream_bench)
