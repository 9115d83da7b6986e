// a count of the arithmetic the layers ran, for benchmarks and the learner's throughput line.
#pragma once
#include <cstdint>

namespace mcil::nn {

// 2 x the multiply-adds of every GEMM the layers (nn/layers.h) ran in this process, on all
// threads: the FLOPs that benchmarks divide by wall time (elementwise work and the mixture head
// not counted).
uint64_t gemm_flops();

}  // namespace mcil::nn
