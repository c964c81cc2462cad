# The `codiff` CLI: parses flags, loads config, calls the libraries. Built as build/codiff.
# Where the shipped weights and scenarios are: for the CLI and the benchmarks (tools/shipped.h).
add_library(codiff_shipped STATIC shipped_weights.cpp)
codiff_target_defaults(codiff_shipped)
target_link_libraries(codiff_shipped PRIVATE codiff_base)
target_compile_definitions(codiff_shipped PRIVATE CODIFF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(codiff codiff.cpp cache_command.cpp calib_bench_command.cpp dataset_command.cpp detect_command.cpp eval_command.cpp paper_command.cpp scan_command.cpp
  drive_command.cpp run_command.cpp simulate_command.cpp sweep_command.cpp traffic_command.cpp
  train_command.cpp)
codiff_target_defaults(codiff)
target_link_libraries(codiff PRIVATE MPI::MPI_CXX codiff_shipped codiff_cache codiff_drive_loop codiff_run codiff_cooperative codiff_detector codiff_tcm_training codiff_pipeline yaml-cpp CLI11::CLI11 nlohmann_json::nlohmann_json)
set_target_properties(codiff PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
target_compile_definitions(codiff PRIVATE CODIFF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Benchmark programs are not part of the default build (they are three of its slowest torch
# translation units): `cmake --build build --target benches` builds them; CI does.
add_subdirectory(bench EXCLUDE_FROM_ALL)
add_subdirectory(python)
