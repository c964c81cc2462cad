# One executable, compiled as one translation unit (torch's headers parsed once).
codiff_test(tcm_test SOURCES diffusion_test.cpp tcm_layers_test.cpp tcm_trainer_test.cpp
            LIBS codiff_tcm_training)
codiff_torch_unity(tcm_test)

# The latent level and the arms trained on it.
codiff_test(latent_level_test SOURCES latent_level_test.cpp LIBS codiff_tcm_training codiff_cache)
