# codiff_run: experiments as data — the run specification (run_spec.h), the one function that
# runs one (run_episodes.h) and sweeps of them as resumable jobs (sweep.h).
add_library(codiff_run
  run_episodes.cpp
  run_spec.cpp
  sweep.cpp
)
codiff_target_defaults(codiff_run)
target_link_libraries(codiff_run
  PUBLIC codiff_cooperative
  PRIVATE nlohmann_json::nlohmann_json)
