# Golden outputs: every cell of a small `codiff run`, a small `codiff sweep` (label default) and
# `codiff paper --quick` (label paper), on copies of the weights and the scenario they were
# recorded with (models/, intersection.yaml here), so that later weights do not move them.
codiff_test(golden_test SOURCES golden_test.cpp LIBS codiff_sim nlohmann_json::nlohmann_json)
add_dependencies(golden_test codiff)
codiff_test(golden_paper_test SOURCES golden_paper_test.cpp LABEL paper
  LIBS codiff_sim nlohmann_json::nlohmann_json)
add_dependencies(golden_paper_test codiff)
