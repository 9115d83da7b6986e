mcil_add_test(test_evaluator SOURCES evaluator_test.cc LIBS mcil_evaluator)
mcil_add_test(test_evaluator_cli SOURCES cli_test.cc LIBS mcil_evaluator)
add_dependencies(test_evaluator_cli mcil)  # it runs the binary (mcil eval, mcil results)
target_compile_definitions(test_evaluator_cli PRIVATE MCIL_TEST_PYTHON="${MCIL_PYTHON}")  # results --png
# where episodes start (mcil eval --starts neutral|after_task): after another task's scripted skill; how
# the results file records the scheme.
mcil_add_test(test_evaluator_starts SOURCES starts_test.cc LIBS mcil_evaluator)
# trained-model files: non-finite parameters refused on save and load; fuzzed files.
mcil_add_test(test_evaluator_model_file SOURCES model_file_test.cc LIBS mcil_evaluator)
# live evaluation through the binary: mcil learn publishing + mcil eval --live (kill -9, late joiner).
mcil_add_test(test_evaluator_live SOURCES live_test.cc LIBS mcil_evaluator TIMEOUT 300)
add_dependencies(test_evaluator_live mcil)
# mcil dashboard: the model and drawing alone, then the binary (plain lines, an 80x24 pty).
mcil_add_test(test_dashboard SOURCES dashboard_test.cc LIBS mcil_evaluator)
mcil_add_test(test_dashboard_cli SOURCES dashboard_cli_test.cc LIBS mcil_evaluator mcil_net TIMEOUT 120)
add_dependencies(test_dashboard_cli mcil)
# mcil interact: events, the line reader, a piped script on an untrained checkpoint.
mcil_add_test(test_interact SOURCES interact_test.cc LIBS mcil_evaluator TIMEOUT 120)
add_dependencies(test_interact mcil)
# evaluator/plots.py (the charts; matplotlib): its pytest file, with ${MCIL_PYTHON} as python_mcil is
# run (python/CMakeLists.txt); registered when that Python has pytest, numpy and matplotlib.
execute_process(COMMAND ${MCIL_PYTHON} -c "import pytest, numpy, matplotlib" RESULT_VARIABLE _mcil_plots_deps
                OUTPUT_QUIET ERROR_QUIET)
if(_mcil_plots_deps EQUAL 0)
  add_test(NAME evaluator_plots COMMAND ${MCIL_PYTHON} -m pytest -q -rs -p no:cacheprovider
                                        ${CMAKE_CURRENT_SOURCE_DIR}/test_plots.py)
  set_tests_properties(evaluator_plots PROPERTIES SKIP_REGULAR_EXPRESSION "[0-9]+ skipped" TIMEOUT 300)
else()
  message(STATUS "evaluator: pytest, numpy or matplotlib missing for ${MCIL_PYTHON} (apt-get install python3-pytest "
                 "python3-matplotlib); the evaluator_plots test is not registered")
endif()
