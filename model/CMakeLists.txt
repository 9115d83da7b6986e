# multicontext Latent Motor Plans: perception, goal encoders, posterior/prior/policy, MCIL loss,
# the acting policy and a single-process trainer (model/README.md).
add_library(mcil_model STATIC batch.cc model.cc policy.cc synthetic.cc trainer.cc)
target_link_libraries(mcil_model PUBLIC mcil_nn mcil_proto mcil_common)
