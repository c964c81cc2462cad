codiff_test(cli_test SOURCES cli_test.cpp LIBS codiff_sim)
add_dependencies(cli_test codiff)
