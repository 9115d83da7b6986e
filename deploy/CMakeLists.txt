# `mcil run`: the local launcher of the whole pipeline.
add_library(mcil_deploy STATIC run.cc)
target_link_libraries(mcil_deploy PUBLIC mcil_learner mcil_replay mcil_net mcil_proto mcil_common)
