# The fusion tests speak torch (the warp takes tensors): its imported targets are per directory.
codiff_test(warp_test SOURCES warp_test.cpp LIBS codiff_fusion)
codiff_test(feature_fusion_test SOURCES feature_fusion_test.cpp LIBS codiff_fusion)
codiff_test(intermediate_test SOURCES intermediate_test.cpp LIBS codiff_fusion)
codiff_test(training_test SOURCES training_test.cpp LIBS codiff_fusion)
