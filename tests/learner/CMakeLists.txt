add_executable(dist_main dist_main.cc)
target_link_libraries(dist_main PRIVATE mcil_learner)
mcil_add_test(test_dist SOURCES dist_test.cc LIBS mcil_learner)
add_dependencies(test_dist dist_main)
