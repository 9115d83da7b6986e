mcil_add_test(test_evaluator SOURCES evaluator_test.cc LIBS mcil_evaluator)
mcil_add_test(test_evaluator_cli SOURCES cli_test.cc LIBS mcil_evaluator)
