# codiff_cache: the training cache — simulated episodes written once into episode files and read
# back in a shuffled order by `codiff train` (level 1: frames). Torch-free.
add_library(codiff_cache episode_file.cpp frame_cache.cpp)
codiff_target_defaults(codiff_cache)
target_link_libraries(codiff_cache PUBLIC codiff_pipeline PRIVATE nlohmann_json::nlohmann_json)
