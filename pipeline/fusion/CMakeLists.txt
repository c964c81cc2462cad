# codiff_fusion: intermediate (feature) fusion — warping received BEV feature maps into the ego's
# frame and the fusion methods over them (libtorch, CPU).
add_library(codiff_fusion
  feature_fusion.cpp
  intermediate.cpp
  training.cpp
  warp.cpp
)
codiff_target_defaults(codiff_fusion)
target_link_libraries(codiff_fusion
  PUBLIC codiff_detector codiff_calib ${TORCH_LIBRARIES})
# Torch's headers are not warning-clean under -Wpedantic -Wshadow.
target_include_directories(codiff_fusion SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
