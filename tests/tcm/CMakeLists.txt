codiff_test(diffusion_test SOURCES diffusion_test.cpp LIBS codiff_tcm)
