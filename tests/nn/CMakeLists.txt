mcil_add_test(test_nn_layers SOURCES layers_test.cc LIBS mcil_nn)
mcil_add_test(test_nn_params SOURCES params_test.cc LIBS mcil_nn)
mcil_add_test(test_nn_checkpoint SOURCES checkpoint_test.cc LIBS mcil_nn)
target_compile_options(test_nn_layers PRIVATE -Wno-maybe-uninitialized -Wno-uninitialized)
