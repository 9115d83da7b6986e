// OpenMP loops that do not enter OpenMP when they run serially (internal to nn/).
// libgomp allocates (and frees) a thread team for every parallel region that runs on ONE thread
// (an `if (false)` clause, OMP_NUM_THREADS=1, or a nested region), while a team of several
// threads is cached and reused; so `#pragma omp parallel ... if (small)` would allocate in every
// call. parallel_for takes the serial path itself instead, so that a training step after the
// first allocates nothing (tests/model/alloc_test.cc).
#pragma once
#include <omp.h>

namespace mcil::nn {

// true when a parallel region for work judged `big` would run on more than one thread.
inline bool go_parallel(bool big) { return big && omp_get_max_threads() > 1 && !omp_in_parallel(); }

// for (i = 0; i < n; i++) body(i), statically scheduled over the threads when go_parallel(big).
template <class I, class Body>
inline void parallel_for(bool big, I n, const Body& body) {
  if (go_parallel(big)) {
#pragma omp parallel for schedule(static)
    for (I i = 0; i < n; i++) body(i);
  } else {
    for (I i = 0; i < n; i++) body(i);
  }
}

}  // namespace mcil::nn
