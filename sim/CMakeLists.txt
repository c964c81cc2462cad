# codiff_sim: the traffic world (scenario schema, SUMO session, actors, agents) and the project's
# shared basics (errors, strict config I/O, seeded RNG, progress bar). The only module that sees SUMO.
add_library(codiff_sim
  agents.cpp
  attacker.cpp
  channel.cpp
  config_io.cpp
  files.cpp
  memory.cpp
  process.cpp
  progress.cpp
  scenario.cpp
  sumo_convert.cpp
  sumo_inputs.cpp
  sumo_libsumo.cpp
  sumo_libtraci.cpp
  traffic.cpp
  traffic_stats.cpp
  world_state.cpp
  world_state_json.cpp
)
codiff_target_defaults(codiff_sim)
target_include_directories(codiff_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(codiff_sim SYSTEM PRIVATE ${SUMO_INCLUDE_DIR})
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
target_link_libraries(codiff_sim
  PUBLIC Eigen3::Eigen yaml-cpp
  PRIVATE nlohmann_json::nlohmann_json ${SUMO_LIBSUMO} ${SUMO_LIBTRACI} Threads::Threads)
