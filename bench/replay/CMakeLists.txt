# shard read throughput: relabeled windows per second out of memory-mapped shards. run by hand;
# results in BENCHMARKS.md ("Shards and collection").
add_executable(bench_replay replay_bench.cc)
target_link_libraries(bench_replay PRIVATE mcil_replay benchmark::benchmark)
