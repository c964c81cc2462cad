# libFuzzer targets (CODIFF_FUZZ=ON, clang, with CODIFF_SANITIZE=address,undefined): each feeds the
# fuzzer's bytes to one reader of files that come from outside. tools/fuzz.sh builds and runs them;
# `ctest -L fuzz` runs a short smoke of every target (CODIFF_FUZZ_SECONDS each) from the seed
# corpus in tests/fuzz/corpus/<target>/. New inputs go to <build>/fuzz/corpus/<target>/, findings
# to <build>/fuzz/artifacts/.
set(CODIFF_FUZZ_SECONDS 12 CACHE STRING "Seconds per target of the ctest fuzz smoke")

function(codiff_fuzz name)
  cmake_parse_arguments(F "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name}_fuzz ${name}_fuzz.cpp ${F_SOURCES})
  codiff_target_defaults(${name}_fuzz)
  target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name}_fuzz PRIVATE ${F_LIBS})
  target_compile_definitions(${name}_fuzz PRIVATE CODIFF_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  set_target_properties(${name}_fuzz PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  set(corpus ${PROJECT_BINARY_DIR}/fuzz/corpus/${name})
  set(artifacts ${PROJECT_BINARY_DIR}/fuzz/artifacts)
  file(MAKE_DIRECTORY ${corpus} ${artifacts})
  set(dict)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${name}.dict)
    set(dict -dict=${CMAKE_CURRENT_SOURCE_DIR}/${name}.dict)
  endif()
  add_test(NAME fuzz_${name}
    COMMAND ${name}_fuzz -max_total_time=${CODIFF_FUZZ_SECONDS} -rss_limit_mb=2048 -timeout=10
            -print_final_stats=1 -artifact_prefix=${artifacts}/${name}- ${dict}
            ${corpus} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  set_tests_properties(fuzz_${name} PROPERTIES LABELS fuzz TIMEOUT 120)
endfunction()

codiff_fuzz(pcd LIBS codiff_lidar)
codiff_fuzz(opv2v LIBS codiff_pipeline)
codiff_fuzz(scenario LIBS codiff_sim)
codiff_fuzz(eval LIBS codiff_pipeline)
# The config reader, the TCM's settings it holds and the centre head's targets, without the rest
# of codiff_detector and codiff_tcm (which need libtorch).
codiff_fuzz(detector_config LIBS codiff_pipeline
  SOURCES ${PROJECT_SOURCE_DIR}/pipeline/detector/detector_config.cpp
          ${PROJECT_SOURCE_DIR}/pipeline/detector/center_head.cpp
          ${PROJECT_SOURCE_DIR}/pipeline/tcm/tcm_config.cpp)
