# replay/: shards on disk, relabeled windows, hindsight annotations (`mcil annotate`).
add_library(mcil_replay STATIC shard.cc windows.cc annotations.cc)
target_link_libraries(mcil_replay PUBLIC mcil_proto mcil_common)
# `mcil annotate` needs the annotator (lang/) and the oracles (sim/).
if(TARGET mcil_lang AND TARGET mcil_sim)
  target_sources(mcil_replay PRIVATE annotate.cc)
  target_link_libraries(mcil_replay PUBLIC mcil_lang mcil_sim)
endif()
