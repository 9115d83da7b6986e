# the data-parallel learner: MPI gradient averaging, in-process batches from the shards,
# checkpoints, `mcil learn` (learner/README.md).
add_library(mcil_learner STATIC dist.cc checkpoints.cc learn.cc publish.cc)
target_link_libraries(mcil_learner PUBLIC MPI::MPI_CXX mcil_model mcil_replay mcil_net mcil_lang mcil_sim mcil_nn mcil_proto
                                          mcil_common OpenMP::OpenMP_CXX)
