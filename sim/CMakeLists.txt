add_subdirectory(base)

# codiff_world: what the world looks like at one tick (world_state.h: actors, poses, classes; road
# geometry) and SUMO's conventions turned into the world frame (sumo_convert.h) — plain data and
# geometry, without SUMO, for the modules that only read a world (calibration, the LiDAR).
add_library(codiff_world
  sumo_convert.cpp
  world_state.cpp
)
codiff_target_defaults(codiff_world)
target_link_libraries(codiff_world PUBLIC Eigen3::Eigen)

# codiff_sim: the traffic world (scenario schema, SUMO session, actors, agents, the channel).
# The only module that sees SUMO.
add_library(codiff_sim
  agents.cpp
  attacker.cpp
  channel.cpp
  scenario.cpp
  sumo_inputs.cpp
  sumo_libsumo.cpp
  sumo_libtraci.cpp
  traci_relay.cpp
  traffic.cpp
  traffic_stats.cpp
  typology.cpp
  world_state_json.cpp
)
codiff_target_defaults(codiff_sim)
target_include_directories(codiff_sim SYSTEM PRIVATE ${SUMO_INCLUDE_DIR})
target_link_libraries(codiff_sim
  PUBLIC codiff_base codiff_world
  PRIVATE nlohmann_json::nlohmann_json ${SUMO_LIBSUMO} ${SUMO_LIBTRACI} Threads::Threads)
