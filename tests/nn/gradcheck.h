// finite-difference gradient checks in double precision.
//
// the checked scalar is L = sum_i out_i * r_i with fixed random weights r, so a layer's backward
// is fed dout = r. each analytic gradient is compared to the central difference
// (L(x + h) - L(x - h)) / 2h, h = 1e-5, with the error measure
//   err = |analytic - numeric| / max(|analytic| + |numeric|, 1e-3)
// (relative for gradients of normal size, absolute 1e-3 * err for near-zero ones).
#pragma once
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "nn/params.h"

namespace mcil::nn::test {

inline constexpr double kFdStep = 1e-5;
inline constexpr double kFdTol = 1e-6;  // max err (above) allowed in double

inline std::vector<double> randn(size_t n, uint64_t seed, double std = 1.0) {
  std::vector<double> v(n);
  Rng rng(seed);
  rng.fill_normal(v.data(), n, 0.0, std);
  return v;
}

inline double dot(const double* a, const double* b, size_t n) {
  double s = 0;
  for (size_t i = 0; i < n; i++) s += a[i] * b[i];
  return s;
}

// perturbs x[i] in place (restoring it) and compares loss() differences to grad[i].
// returns the max error over all entries; reports the worst entry on failure.
inline double fd_max_err(const std::string& what, double* x, const double* grad, size_t n,
                         const std::function<double()>& loss, double tol = kFdTol) {
  double worst = 0;
  size_t wi = 0;
  double wa = 0, wn = 0;
  for (size_t i = 0; i < n; i++) {
    const double x0 = x[i];
    x[i] = x0 + kFdStep;
    const double lp = loss();
    x[i] = x0 - kFdStep;
    const double lm = loss();
    x[i] = x0;
    const double num = (lp - lm) / (2 * kFdStep);
    const double err = std::abs(grad[i] - num) / std::max(std::abs(grad[i]) + std::abs(num), 1e-3);
    if (err > worst) worst = err, wi = i, wa = grad[i], wn = num;
  }
  EXPECT_LT(worst, tol) << what << ": worst entry " << wi << " analytic " << wa << " numeric " << wn;
  return worst;
}

}  // namespace mcil::nn::test
