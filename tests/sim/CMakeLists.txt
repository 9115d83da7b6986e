mcil_add_test(test_sim_env SOURCES env_test.cc LIBS mcil_sim)
mcil_add_test(test_sim_tasks SOURCES tasks_test.cc LIBS mcil_sim)
mcil_add_test(test_sim_scene_facts SOURCES scene_facts_test.cc LIBS mcil_sim)
