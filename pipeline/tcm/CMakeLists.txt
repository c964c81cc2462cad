# codiff_tcm: the Time Calibration Module — noise schedules and the DDPM / DDIM samplers over a
# denoiser callback (libtorch, CPU).
add_library(codiff_tcm
  diffusion.cpp
)
codiff_target_defaults(codiff_tcm)
target_link_libraries(codiff_tcm PUBLIC codiff_sim ${TORCH_LIBRARIES})
# Torch's headers are not warning-clean under -Wpedantic -Wshadow.
target_include_directories(codiff_tcm SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
