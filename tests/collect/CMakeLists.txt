if(TARGET mcil_collect)
  mcil_add_test(test_collect_unit SOURCES collect_unit_test.cc LIBS mcil_collect)
  # runs the mcil binary as a child process (collect, kill, restart, inspect, render).
  mcil_add_test(test_collect_cli SOURCES collect_cli_test.cc LIBS mcil_collect TIMEOUT 600)
  add_dependencies(test_collect_cli mcil)
endif()
