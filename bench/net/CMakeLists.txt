# batch encode+send+receive+decode throughput over tcp loopback; run by hand, see BENCHMARKS.md "Messaging".
add_executable(bench_net net_bench.cc)
target_link_libraries(bench_net PRIVATE mcil_net benchmark::benchmark)
