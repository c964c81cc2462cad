codiff_test(tracker_test SOURCES tracker_test.cpp LIBS codiff_drive)
codiff_test(planner_test SOURCES planner_test.cpp LIBS codiff_drive)
codiff_test(episode_test SOURCES episode_test.cpp LIBS codiff_drive_loop)
codiff_test(drive_sweep_test SOURCES drive_sweep_test.cpp LIBS codiff_drive_loop nlohmann_json::nlohmann_json)
