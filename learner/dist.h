// data-parallel communication between learner ranks (MPI). Works as a single process without
// mpirun too: MPI initialises as a singleton of size 1.
#pragma once
#include <cstddef>
#include <cstdint>

namespace mcil::learner {

class Dist {
 public:
  // calls MPI_Init_thread unless MPI is already initialised; finalises in the destructor if it initialised.
  Dist(int* argc, char*** argv);
  ~Dist();
  Dist(const Dist&) = delete;
  Dist& operator=(const Dist&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }

  // in place: buf = mean over ranks of buf. one collective over the whole contiguous buffer.
  void allreduce_mean(float* buf, size_t n) const;
  // in place: buf = sum over ranks.
  void allreduce_sum(double* buf, size_t n) const;
  // copies root's buffer to every rank (initial parameters, resumed state).
  void broadcast(float* buf, size_t n, int root = 0) const;
  void broadcast(void* bytes, size_t n, int root = 0) const;
  // true on every rank iff every rank passed the same value (e.g. a parameter checksum).
  bool all_equal(uint64_t value) const;
  // any rank's flag set -> true on all (e.g. "stop now", "loss was not finite").
  bool any(bool flag) const;
  void barrier() const;
  // ends every rank of the job now (MPI_Abort): for a failure on one rank only, which would
  // leave the others waiting in a collective (and this one in MPI_Finalize, waiting for them).
  [[noreturn]] void abort(int code) const;

 private:
  int rank_ = 0, size_ = 1;
  bool owns_ = false;
};

}  // namespace mcil::learner
