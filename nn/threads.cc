#include "nn/threads.h"

#include <omp.h>

#include <Eigen/Core>
#include <cstdlib>

namespace mcil::nn {

namespace {
int default_threads() { return omp_get_num_procs(); }
}  // namespace

void set_threads(int n) {
  if (n <= 0) {
    // OMP_NUM_THREADS if set, else every core
    const char* env = std::getenv("OMP_NUM_THREADS");
    n = env && std::atoi(env) > 0 ? std::atoi(env) : default_threads();
  }
  omp_set_num_threads(n);
  Eigen::setNbThreads(n);
}

int threads() { return Eigen::nbThreads(); }

}  // namespace mcil::nn
