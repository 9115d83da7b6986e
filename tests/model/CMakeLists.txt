mcil_add_test(test_model_gradcheck SOURCES gradcheck_test.cc LIBS mcil_model)
mcil_add_test(test_model_torch SOURCES torch_reference_test.cc LIBS mcil_model)
mcil_add_test(test_model_train SOURCES trainer_test.cc LIBS mcil_model)
mcil_add_test(test_model_alloc SOURCES alloc_test.cc LIBS mcil_model)
