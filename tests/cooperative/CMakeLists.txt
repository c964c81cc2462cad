codiff_test(fusion_test SOURCES fusion_test.cpp LIBS codiff_cooperative)
