# codiff_tcm_config: the TCM's settings alone (torch-free), which the detector's config stores.
add_library(codiff_tcm_config tcm_config.cpp)
codiff_target_defaults(codiff_tcm_config)
target_link_libraries(codiff_tcm_config PUBLIC codiff_base)

# codiff_tcm: the Time Calibration Module — noise schedules and the DDPM / DDIM samplers over a
# denoiser callback, the latent codec and the denoiser UNet (libtorch, CPU); its settings are
# torch-free (tcm_config.h), stored with the detector's config.
add_library(codiff_tcm
  diffusion.cpp
  tcm_layers.cpp
)
codiff_target_defaults(codiff_tcm)
codiff_torch_unity(codiff_tcm)
target_link_libraries(codiff_tcm PUBLIC codiff_tcm_config ${TORCH_LIBRARIES})
# Torch's headers are not warning-clean under -Wpedantic -Wshadow.
target_include_directories(codiff_tcm SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})

# codiff_tcm_training: `codiff train tcm`'s stages over cooperative samples (the base fusion
# comes from pipeline/fusion), and the training cache's latent level with the denoiser's training
# on it.
add_library(codiff_tcm_training
  latent_level.cpp
  latent_trainer.cpp
  stage_checkpoint.cpp
  tcm_trainer.cpp
)
codiff_target_defaults(codiff_tcm_training)
target_link_libraries(codiff_tcm_training PUBLIC codiff_fusion codiff_tcm codiff_cache codiff_cooperative
  PRIVATE nlohmann_json::nlohmann_json)
