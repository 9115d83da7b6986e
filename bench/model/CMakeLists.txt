# MCIL model training throughput (run by bench/model/run_vs_torch.sh next to torch_bench.py).
add_executable(bench_model_train bench_model_train.cc)
target_link_libraries(bench_model_train PRIVATE mcil_model)
