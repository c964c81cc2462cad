codiff_test(opv2v_test SOURCES opv2v_test.cpp LIBS codiff_pipeline yaml-cpp)
codiff_test(ground_truth_test SOURCES ground_truth_test.cpp LIBS codiff_pipeline)
codiff_test(evaluator_test SOURCES evaluator_test.cpp LIBS codiff_pipeline)
codiff_test(frame_source_test SOURCES frame_source_test.cpp LIBS codiff_pipeline)
