mcil_add_test(test_sim_env SOURCES env_test.cc LIBS mcil_sim)
mcil_add_test(test_sim_tasks SOURCES tasks_test.cc LIBS mcil_sim)
