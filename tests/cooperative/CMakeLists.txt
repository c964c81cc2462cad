codiff_test(fusion_test SOURCES fusion_test.cpp LIBS codiff_cooperative)
codiff_test(attacks_test SOURCES attacks_test.cpp LIBS codiff_cooperative)
codiff_test(defence_test SOURCES defence_test.cpp LIBS codiff_cooperative)
codiff_test(methods_test SOURCES methods_test.cpp LIBS codiff_cooperative)
