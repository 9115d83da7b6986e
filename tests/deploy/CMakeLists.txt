mcil_add_test(test_deploy_run SOURCES run_test.cc)
add_dependencies(test_deploy_run mcil)
