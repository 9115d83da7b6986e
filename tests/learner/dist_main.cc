// run under mpirun by dist_test: each rank averages a rank-dependent buffer and checks the
// result, then checks all_equal/any agree across ranks. exit code 0 means every check passed.
//
// usage: dist_main [R]   (R: the expected number of ranks; a different communicator size fails)
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "learner/dist.h"

int main(int argc, char** argv) {
  mcil::learner::Dist d(&argc, &argv);
  // mpirun launching R singletons gives R processes of size 1, each of which passes on its own
  if (argc > 1 && d.size() != std::atoi(argv[1])) {
    std::printf("communicator has %d rank(s), expected %s (singletons?)\n", d.size(), argv[1]);
    return 1;
  }
  const int n = 1000003;  // odd size: no accidental alignment luck
  std::vector<float> g(n);
  for (int i = 0; i < n; ++i) g[i] = static_cast<float>((d.rank() + 1) * (i % 97));
  d.allreduce_mean(g.data(), g.size());
  // mean over ranks r of (r+1)*k = k*(R+1)/2
  const float f = (d.size() + 1) / 2.0f;
  int bad = 0;
  for (int i = 0; i < n; ++i)
    if (std::fabs(g[i] - f * (i % 97)) > 1e-4f * (1 + f * (i % 97))) ++bad;
  if (!d.all_equal(12345)) ++bad;
  if (d.size() > 1 && d.all_equal(static_cast<uint64_t>(d.rank()))) ++bad;
  if (d.any(false)) ++bad;
  if (!d.any(d.rank() == d.size() - 1)) ++bad;
  std::vector<float> b(17, static_cast<float>(d.rank()));
  d.broadcast(b.data(), b.size(), 0);
  for (float x : b) bad += x != 0.0f;
  std::printf("rank %d/%d: %d bad\n", d.rank(), d.size(), bad);
  return bad == 0 ? 0 : 1;
}
