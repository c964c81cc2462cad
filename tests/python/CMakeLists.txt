# Tests of the Python module `codiff` (tools/python), run by the interpreter it is built for
# (CODIFF_PYTHON, Debian's /usr/bin/python3 with numpy), from the build tree. One ctest test per
# file, so that ctest -j2 runs two of them at once.
# The worked PyTorch example trains for ~20 s: label `examples`, which CI runs after the default
# suite.
foreach(name world channel study drive readme evaluate torch_example torchscript)
  add_test(NAME Python.${name}
           COMMAND ${CODIFF_PYTHON} -m unittest -v test_${name}
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set(label default)
  if(name STREQUAL "torch_example")
    set(label examples)
  endif()
  set_tests_properties(Python.${name} PROPERTIES LABELS ${label}
    ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;CODIFF_SOURCE_DIR=${PROJECT_SOURCE_DIR};CODIFF_BINARY_DIR=${PROJECT_BINARY_DIR};OMP_WAIT_POLICY=PASSIVE")
endforeach()
