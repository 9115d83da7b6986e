# replay/: shards on disk, relabeled windows, hindsight annotations (`mcil annotate`), the
# context-dataset batch builder (learner in-process, and `mcil loader`).
add_library(mcil_replay STATIC shard.cc windows.cc annotations.cc)
target_link_libraries(mcil_replay PUBLIC mcil_proto mcil_common)
# `mcil annotate` and the batch builder need the annotator/tokenizer (lang/), the oracles and
# action range (sim/) and the model's Batch and action coding (model/).
if(TARGET mcil_lang AND TARGET mcil_sim AND TARGET mcil_model)
  target_sources(mcil_replay PRIVATE annotate.cc batch_builder.cc loader.cc)
  # `mcil loader` and the learner's LoaderFeed send/receive batches over net/.
  target_link_libraries(mcil_replay PUBLIC mcil_lang mcil_sim mcil_model mcil_net)
  # lang_pretrained datasets embed their instructions with the pretrained encoder (lang/use/).
  target_link_libraries(mcil_replay PUBLIC mcil_use)
endif()
