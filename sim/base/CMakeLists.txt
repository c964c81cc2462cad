# codiff_base: the basics every module shares and that know nothing of traffic, sensors or
# networks — the one error type (error.h), strict YAML config I/O (config_io.h), the seeded RNG
# (random.h), atomic files and the content-addressed cache (files.h), child processes
# (process.h), the progress bar, the stopwatch and the allocator setting (memory.h).
add_library(codiff_base
  config_io.cpp
  files.cpp
  memory.cpp
  process.cpp
  progress.cpp
)
codiff_target_defaults(codiff_base)
# config_io.h speaks yaml-cpp in its public templates.
target_link_libraries(codiff_base PUBLIC yaml-cpp PRIVATE Threads::Threads)
