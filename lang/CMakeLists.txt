# language: the paraphrase grammar and instruction sets, the hindsight annotator, the subword
# tokenizer for the from-scratch encoder, and `mcil phrases`. lang/use/ (pretrained encoder) has
# its own library.
add_library(mcil_lang STATIC grammar.cc phrases.cc people.cc tokenizer.cc annotator.cc synth.cc phrases_cmd.cc)
target_link_libraries(mcil_lang PUBLIC mcil_proto mcil_common)
if(TARGET mcil_sim)
  target_link_libraries(mcil_lang PUBLIC mcil_sim)
endif()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/use/CMakeLists.txt)
  add_subdirectory(use)
endif()
