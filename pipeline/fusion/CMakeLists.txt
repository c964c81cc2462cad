# codiff_fusion: intermediate (feature) fusion — warping received BEV feature maps into the ego's
# frame, the fusion methods over them and the learnt layers of V2VNet and V2X-ViT, attached with
# the TCM's to the detector they were trained with (libtorch, CPU).
add_library(codiff_fusion
  feature_fusion.cpp
  fusion_layers.cpp
  intermediate.cpp
  training.cpp
  warp.cpp
)
codiff_target_defaults(codiff_fusion)
codiff_torch_unity(codiff_fusion)
target_link_libraries(codiff_fusion
  PUBLIC codiff_detector codiff_calib codiff_tcm ${TORCH_LIBRARIES})
# Torch's headers are not warning-clean under -Wpedantic -Wshadow.
target_include_directories(codiff_fusion SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
