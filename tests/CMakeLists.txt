# gtest suite, mirroring the sources: tests/<module>/<file>_test.cpp.
# Labels: "default" runs in CI and in the README's test command; "extended" (slow smoke tests of
# training, listed by EXTENDED as gtest filters) runs in CI after it; "slow" is opt-in (README).
include(GoogleTest)

function(codiff_test name)
  cmake_parse_arguments(T "" "LABEL;EXTENDED" "SOURCES;LIBS" ${ARGN})
  if(NOT T_LABEL)
    set(T_LABEL default)
  endif()
  add_executable(${name} ${T_SOURCES})
  codiff_target_defaults(${name})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    CODIFF_SOURCE_DIR="${PROJECT_SOURCE_DIR}" CODIFF_BINARY_DIR="${PROJECT_BINARY_DIR}")
  # ctest -j2 runs two tests at once, each with torch's OpenMP threads: libgomp's waiting
  # threads spin by default and steal the other test's cores (two small `codiff run`s at once
  # took 13-35 s instead of 4-9 s). Passive waiters sleep.
  if(T_EXTENDED)
    gtest_discover_tests(${name} TEST_FILTER "-${T_EXTENDED}"
                         PROPERTIES LABELS ${T_LABEL} ENVIRONMENT OMP_WAIT_POLICY=PASSIVE
                         DISCOVERY_TIMEOUT 60)
    gtest_discover_tests(${name} TEST_FILTER "${T_EXTENDED}"
                         PROPERTIES LABELS extended ENVIRONMENT OMP_WAIT_POLICY=PASSIVE
                         DISCOVERY_TIMEOUT 60)
  else()
    gtest_discover_tests(${name} PROPERTIES LABELS ${T_LABEL} ENVIRONMENT OMP_WAIT_POLICY=PASSIVE
                         DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

add_subdirectory(sim)
add_subdirectory(tools)
add_subdirectory(lidar)
add_subdirectory(pipeline)
add_subdirectory(cache)
add_subdirectory(calib)
add_subdirectory(detector)
add_subdirectory(cooperative)
add_subdirectory(fusion)
add_subdirectory(tcm)
add_subdirectory(run)
add_subdirectory(drive)
add_subdirectory(golden)
add_subdirectory(python)

# Module hygiene: the BEV boxes, pose calibration and the drive core (tracker, planner) link
# without SUMO, Embree or torch.
add_test(NAME LinkCheck.PureMathTargetsPullNoSumoEmbreeOrTorch
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/link_check.sh $<TARGET_FILE:bev_box_test>
                 $<TARGET_FILE:hungarian_test> $<TARGET_FILE:aligner_test>
                 $<TARGET_FILE:tracker_test> $<TARGET_FILE:planner_test>)
set_tests_properties(LinkCheck.PureMathTargetsPullNoSumoEmbreeOrTorch PROPERTIES LABELS default)
