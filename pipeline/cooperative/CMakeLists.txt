# codiff_cooperative: cooperative methods (late, early and feature fusion) and the online runner that chains
# detector -> channel -> aligner -> fusion -> evaluator each tick.
add_library(codiff_cooperative
  attacks.cpp
  calibration_study.cpp
  defence.cpp
  free_space.cpp
  fusion_validation.cpp
  fusion.cpp
  methods.cpp
  runner.cpp
  runner_held.cpp
  runner_report.cpp
  tally.cpp
  torchscript_method.cpp
)
codiff_target_defaults(codiff_cooperative)
target_link_libraries(codiff_cooperative
  PUBLIC codiff_detector codiff_calib codiff_fusion
  PRIVATE nlohmann_json::nlohmann_json Threads::Threads ${TORCH_LIBRARIES})
# Only torchscript_method.cpp includes torch (<torch/script.h>: a user's TorchScript method);
# its headers are not warning-clean under -Wpedantic -Wshadow.
target_include_directories(codiff_cooperative SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
