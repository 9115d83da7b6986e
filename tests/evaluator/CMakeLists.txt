mcil_add_test(test_evaluator SOURCES evaluator_test.cc LIBS mcil_evaluator)
mcil_add_test(test_evaluator_cli SOURCES cli_test.cc LIBS mcil_evaluator)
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
# evaluator/plot_curve.py (matplotlib, Debian's python3-matplotlib for /usr/bin/python3).
add_test(NAME evaluator_plot_curve COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/plot_curve_test.py)
