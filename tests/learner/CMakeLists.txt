add_executable(dist_main dist_main.cc)
target_link_libraries(dist_main PRIVATE mcil_learner)
mcil_add_test(test_dist SOURCES dist_test.cc LIBS mcil_learner)
add_dependencies(test_dist dist_main)

# the learner end to end: runs the mcil binary (collect, annotate, learn) and step_main under mpirun.
add_executable(step_main step_main.cc)
target_link_libraries(step_main PRIVATE mcil_learner)
target_compile_definitions(step_main PRIVATE MCIL_SOURCE_DIR="${CMAKE_SOURCE_DIR}" MCIL_BINARY_DIR="${CMAKE_BINARY_DIR}")
mcil_add_test(test_learner SOURCES learner_test.cc LIBS mcil_learner TIMEOUT 600)
add_dependencies(test_learner step_main mcil)
mcil_add_test(test_lr_schedule SOURCES schedule_test.cc LIBS mcil_learner)
# checkpoint files without the binary: non-finite values refused on save and resume, fuzzed files.
mcil_add_test(test_learner_checkpoints SOURCES checkpoints_test.cc LIBS mcil_learner)
# a resumed learner's dashboard history read from its metrics file (learner/publish.h).
mcil_add_test(test_learner_publish SOURCES publish_test.cc LIBS mcil_learner)
