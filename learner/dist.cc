#include "learner/dist.h"

#include <mpi.h>

#include <climits>
#include <cstdlib>
#include <stdexcept>
#include <string>

namespace mcil::learner {

namespace {
void check(int rc, const char* what) {
  if (rc != MPI_SUCCESS)
    throw std::runtime_error(std::string("MPI ") + what + " failed (code " + std::to_string(rc) + ")");
}
// MPI counts are ints; split large buffers into pieces below INT_MAX elements.
constexpr size_t kChunk = size_t{1} << 30;
}  // namespace

Dist::Dist(int* argc, char*** argv) {
  int inited = 0;
  MPI_Initialized(&inited);
  if (!inited) {
    int provided = 0;
    check(MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided), "init");
    owns_ = true;
  }
  MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &size_);
}

Dist::~Dist() {
  if (owns_) MPI_Finalize();
}

void Dist::abort(int code) const {
  MPI_Abort(MPI_COMM_WORLD, code);
  std::_Exit(code);  // MPI_Abort does not return; in case an implementation does
}

void Dist::allreduce_mean(float* buf, size_t n) const {
  if (size_ == 1) return;
  for (size_t off = 0; off < n; off += kChunk) {
    const int c = static_cast<int>(std::min(kChunk, n - off));
    check(MPI_Allreduce(MPI_IN_PLACE, buf + off, c, MPI_FLOAT, MPI_SUM, MPI_COMM_WORLD), "allreduce");
  }
  const float inv = 1.0f / static_cast<float>(size_);
  for (size_t i = 0; i < n; ++i) buf[i] *= inv;
}

void Dist::allreduce_sum(double* buf, size_t n) const {
  if (size_ == 1) return;
  for (size_t off = 0; off < n; off += kChunk) {
    const int c = static_cast<int>(std::min(kChunk, n - off));
    check(MPI_Allreduce(MPI_IN_PLACE, buf + off, c, MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD), "allreduce");
  }
}

void Dist::broadcast(float* buf, size_t n, int root) const {
  if (size_ == 1) return;
  for (size_t off = 0; off < n; off += kChunk) {
    const int c = static_cast<int>(std::min(kChunk, n - off));
    check(MPI_Bcast(buf + off, c, MPI_FLOAT, root, MPI_COMM_WORLD), "broadcast");
  }
}

void Dist::broadcast(void* bytes, size_t n, int root) const {
  if (size_ == 1) return;
  auto* p = static_cast<char*>(bytes);
  for (size_t off = 0; off < n; off += kChunk) {
    const int c = static_cast<int>(std::min(kChunk, n - off));
    check(MPI_Bcast(p + off, c, MPI_BYTE, root, MPI_COMM_WORLD), "broadcast");
  }
}

bool Dist::all_equal(uint64_t value) const {
  if (size_ == 1) return true;
  unsigned long long v = value, lo = 0, hi = 0;
  check(MPI_Allreduce(&v, &lo, 1, MPI_UNSIGNED_LONG_LONG, MPI_MIN, MPI_COMM_WORLD), "allreduce");
  check(MPI_Allreduce(&v, &hi, 1, MPI_UNSIGNED_LONG_LONG, MPI_MAX, MPI_COMM_WORLD), "allreduce");
  return lo == hi;
}

bool Dist::any(bool flag) const {
  if (size_ == 1) return flag;
  int f = flag ? 1 : 0, out = 0;
  check(MPI_Allreduce(&f, &out, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD), "allreduce");
  return out != 0;
}

void Dist::barrier() const {
  if (size_ > 1) check(MPI_Barrier(MPI_COMM_WORLD), "barrier");
}

}  // namespace mcil::learner
