mcil_add_test(test_actors_skills SOURCES skills_test.cc LIBS mcil_actors TIMEOUT 600)
mcil_add_test(test_actors_play SOURCES play_test.cc LIBS mcil_actors TIMEOUT 600)
