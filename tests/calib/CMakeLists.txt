codiff_test(hungarian_test SOURCES hungarian_test.cpp LIBS codiff_calib)
codiff_test(box_graph_test SOURCES box_graph_test.cpp LIBS codiff_calib)
# The residuals are Ceres cost functions: the test evaluates them directly.
codiff_test(pose_graph_test SOURCES pose_graph_test.cpp LIBS codiff_calib Ceres::ceres)
codiff_test(aligner_test SOURCES aligner_test.cpp LIBS codiff_calib)
codiff_test(aligner_statistics_test SOURCES aligner_statistics_test.cpp LIBS codiff_calib)
