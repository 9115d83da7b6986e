// thread count for nn/ kernels: Eigen's GEMM threads and the OpenMP loops in layers.
// on an idle machine 2 threads speed up the large GEMMs; on a busy one (load above the core
// count) Eigen's parallel GEMM busy-waits on descheduled threads and runs several times slower
// than 1 thread (see BENCHMARKS.md, nn), so callers choose.
#pragma once

namespace mcil::nn {
// n >= 1 threads for Eigen and OpenMP in this process; n <= 0 restores the default (all cores
// or OMP_NUM_THREADS).
void set_threads(int n);
// the number of threads kernels will use now.
int threads();
}  // namespace mcil::nn
