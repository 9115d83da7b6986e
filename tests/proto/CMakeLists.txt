mcil_add_test(test_config SOURCES config_test.cc LIBS mcil_proto)
