# sentence-encoder speed: cold (uncached) sentences per second, cached lookups, tokenizer.
# run by hand: build-X/bench/lang_use/bench_lang_use (needs deploy/fetch-encoder.sh); see BENCHMARKS.md.
if(NOT TARGET mcil_use)
  return()
endif()
add_executable(bench_lang_use bench_use.cc)
target_link_libraries(bench_lang_use PRIVATE mcil_use benchmark::benchmark)
target_compile_definitions(bench_lang_use PRIVATE MCIL_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
