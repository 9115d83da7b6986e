# Google Benchmark of nn/ layers (forward+backward); run by hand, results in BENCHMARKS.md.
add_executable(bench_nn nn_bench.cc)
target_link_libraries(bench_nn PRIVATE mcil_nn benchmark::benchmark)
target_compile_options(bench_nn PRIVATE -Wno-maybe-uninitialized -Wno-uninitialized)
