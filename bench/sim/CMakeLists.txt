# env stepping against raw mj_step on the same model, and pixel frames per second.
add_executable(bench_sim env_bench.cc)
target_link_libraries(bench_sim PRIVATE mcil_sim benchmark::benchmark)
