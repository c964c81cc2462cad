# The Python module `codiff` (pybind11): the library's world, methods, studies and evaluator for
# Python users. Built against Debian's interpreter, named here because another python3 earlier on
# PATH (pyenv, a venv) may lack numpy; -DCODIFF_PYTHON=/path/to/python3 picks another.
# Importable from the build tree: PYTHONPATH=build/python /usr/bin/python3 -c "import codiff".
set(CODIFF_PYTHON /usr/bin/python3 CACHE FILEPATH "The Python interpreter the codiff module is built for")
set(Python_EXECUTABLE ${CODIFF_PYTHON})
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.6 CONFIG REQUIRED)

# NO_EXTRAS: no link-time optimisation (it made linking the module a minute slower).
pybind11_add_module(codiff_python MODULE NO_EXTRAS module.cpp world.cpp channel.cpp study.cpp drive.cpp
                    evaluate.cpp)
codiff_target_defaults(codiff_python)
target_link_libraries(codiff_python PRIVATE codiff_shipped codiff_drive_loop codiff_run codiff_cooperative
                                            codiff_detector codiff_pipeline codiff_base)
set_target_properties(codiff_python PROPERTIES OUTPUT_NAME codiff
                      LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
