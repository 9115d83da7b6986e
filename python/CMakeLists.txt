# python/: the `mcil` Python module (pybind11, python/README.md) and its pytest suite. Added by the
# top CMakeLists.txt only when pybind11 and the headers of ${MCIL_PYTHON} (Debian's /usr/bin/python3)
# were found. The module lands in build/python: PYTHONPATH=build/python /usr/bin/python3 -c "import mcil".
# NO_EXTRAS: no LTO and no strip (the parts are plain static libraries built with the same flags).
pybind11_add_module(mcil_python MODULE NO_EXTRAS mcil_module.cc)
set_target_properties(mcil_python PROPERTIES OUTPUT_NAME mcil LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(mcil_python PRIVATE mcil_evaluator mcil_replay mcil_collect mcil_actors mcil_sim mcil_model
                      mcil_nn mcil_use mcil_lang mcil_proto mcil_common)

# the pytest suite (python/tests), run by ctest with the module on PYTHONPATH and the mcil binary in
# MCIL_BIN (the tests make their checkpoint, shards, annotations and results with it).
execute_process(COMMAND ${MCIL_PYTHON} -c "import pytest, numpy" RESULT_VARIABLE _mcil_py_test_deps OUTPUT_QUIET
                ERROR_QUIET)
if(_mcil_py_test_deps EQUAL 0)
  # -rs prints each skip's reason; a skip marks the whole ctest test Skipped (deploy/test.sh counts it)
  add_test(NAME python_mcil COMMAND ${MCIL_PYTHON} -m pytest -q -rs -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_mcil PROPERTIES
                       ENVIRONMENT "PYTHONPATH=$<TARGET_FILE_DIR:mcil_python>;MCIL_BIN=$<TARGET_FILE:mcil>"
                       SKIP_REGULAR_EXPRESSION "[0-9]+ skipped" TIMEOUT 600)
else()
  message(STATUS "python: pytest or numpy missing for ${MCIL_PYTHON} (apt-get install python3-pytest python3-numpy); "
                 "the python_mcil test is not registered")
endif()
