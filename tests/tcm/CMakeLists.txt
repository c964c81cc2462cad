codiff_test(diffusion_test SOURCES diffusion_test.cpp LIBS codiff_tcm)
codiff_test(tcm_layers_test SOURCES tcm_layers_test.cpp LIBS codiff_tcm)
codiff_test(tcm_trainer_test SOURCES tcm_trainer_test.cpp LIBS codiff_tcm_training)
