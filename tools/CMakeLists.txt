# The `codiff` CLI: parses flags, loads config, calls the libraries. Built as build/codiff.
add_executable(codiff codiff.cpp dataset_command.cpp eval_command.cpp scan_command.cpp simulate_command.cpp traffic_command.cpp)
codiff_target_defaults(codiff)
target_link_libraries(codiff PRIVATE codiff_pipeline CLI11::CLI11 nlohmann_json::nlohmann_json)
set_target_properties(codiff PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})

add_subdirectory(bench)
