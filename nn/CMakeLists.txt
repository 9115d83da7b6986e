# layers with hand-written backward, parameter buffers, Adam, checkpoints.
add_library(mcil_nn STATIC params.cc layers.cc checkpoint.cc threads.cc)
target_link_libraries(mcil_nn PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX mcil_proto mcil_common)
# eigen's avx512 kernels trip gcc 12's maybe-uninitialized analysis; not our code.
target_compile_options(mcil_nn PRIVATE -Wno-maybe-uninitialized -Wno-uninitialized)
