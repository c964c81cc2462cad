# The fusion tests speak torch (the warp takes tensors): its imported targets are per directory.
# One executable, compiled as one translation unit (torch's headers parsed once).
codiff_test(fusion_layers_test SOURCES warp_test.cpp feature_fusion_test.cpp intermediate_test.cpp
            training_test.cpp LIBS codiff_fusion
            EXTENDED FrozenAndEndToEnd/FusionTrainingModes.*)
codiff_torch_unity(fusion_layers_test)
