# common/: command-line flags and the log limiter alone, then numbers from flags and config files through the binary.
mcil_add_test(test_flags SOURCES flags_test.cc LIBS mcil_common)
mcil_add_test(test_log SOURCES log_test.cc LIBS mcil_common)
if(TARGET mcil)
  mcil_add_test(test_cli_numbers SOURCES cli_numbers_test.cc TIMEOUT 120)
  add_dependencies(test_cli_numbers mcil)
endif()
