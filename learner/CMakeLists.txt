# the data-parallel learner: MPI gradient averaging, checkpoints, `mcil learn`.
add_library(mcil_learner STATIC dist.cc)
target_link_libraries(mcil_learner PUBLIC MPI::MPI_CXX mcil_common)
