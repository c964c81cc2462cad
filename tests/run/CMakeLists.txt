codiff_test(sweep_test SOURCES sweep_test.cpp LIBS codiff_run)
codiff_test(run_spec_test SOURCES run_spec_test.cpp LIBS codiff_run)
codiff_test(registry_test SOURCES registry_test.cpp LIBS codiff_run)
