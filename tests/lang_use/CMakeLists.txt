# lang/use tests. the tokenizer and weights-reader tests use committed fixtures; the encoder tests
# need deploy/fetch-encoder.sh to have filled data/encoders/use-lite and SKIP (with the reason) without it.
if(NOT TARGET mcil_use)
  return()  # lang/use not in this build yet (lang/CMakeLists.txt adds it)
endif()
mcil_add_test(lang_use_tokenizer_test SOURCES tokenizer_test.cc test_util.cc LIBS mcil_use)
mcil_add_test(lang_use_weights_test SOURCES weights_test.cc test_util.cc LIBS mcil_use)
# the weights manifest and the vocabulary on crafted, truncated and bit-flipped files.
mcil_add_test(lang_use_files_fuzz_test SOURCES files_fuzz_test.cc test_util.cc LIBS mcil_use)
mcil_add_test(lang_use_encoder_test SOURCES encoder_test.cc test_util.cc LIBS mcil_use)
