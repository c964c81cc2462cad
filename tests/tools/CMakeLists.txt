codiff_test(cli_test SOURCES cli_test.cpp LIBS codiff_sim)
add_dependencies(cli_test codiff)
codiff_test(detector_cli_test SOURCES detector_cli_test.cpp LIBS codiff_sim)
add_dependencies(detector_cli_test codiff)
