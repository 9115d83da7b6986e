# layers with hand-written backward, parameter buffers, Adam, checkpoints.
add_library(mcil_nn STATIC params.cc layers.cc checkpoint.cc threads.cc)
target_link_libraries(mcil_nn PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX mcil_proto mcil_common)
# eigen's avx512 kernels trip gcc 12's maybe-uninitialized analysis; not our code.
target_compile_options(mcil_nn PRIVATE -Wno-maybe-uninitialized -Wno-uninitialized)
# single-threaded Eigen GEMMs keep their packed blocks (at most ~1.3 MB per product with Eigen
# 3.4's blocking heuristic) on the stack instead of malloc: no allocation in a training step
# (nn/layers.cc gemm, tests/model/alloc_test.cc). Defined project-wide in the top-level
# CMakeLists.txt so that every Eigen user instantiates the products the same way.
