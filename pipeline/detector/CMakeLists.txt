# codiff_detector: the single-agent PointPillars detector with uncertainty (libtorch, CPU). It knows
# nothing of fusion or diffusion: a method's layers are attached to its network by pipeline/fusion.
# Only network.cpp, detector.cpp and trainer.cpp include <torch/torch.h>.
add_library(codiff_detector
  center_head.cpp
  detector.cpp
  detector_config.cpp
  network.cpp
  nms.cpp
  pillars.cpp
  trainer.cpp
  training_stream.cpp
  validation.cpp
)
codiff_target_defaults(codiff_detector)
codiff_torch_unity(codiff_detector)
target_link_libraries(codiff_detector
  PUBLIC codiff_pipeline codiff_tcm_config
  PRIVATE ${TORCH_LIBRARIES} yaml-cpp)
# Torch's headers are not warning-clean under -Wpedantic -Wshadow.
target_include_directories(codiff_detector SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
