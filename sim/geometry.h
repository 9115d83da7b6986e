// small geometry on state vectors, shared by the oracles (tasks.cc), the skills (actors/) and the
// annotator (lang/): header-only, float arithmetic exactly as each of them wrote it before.
#pragma once
#include <cmath>

namespace mcil::sim {

inline constexpr float kPi = 3.14159265f;

// euclidean distance between two 3-vectors (e.g. state + kGripperPos and state + kBlockPos).
inline float dist3(const float* a, const float* b) {
  float dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

// an angle (difference) mod pi, in [-pi/2, pi/2): the block is symmetric under a half turn.
inline float wrap_half(float a) {
  a = std::fmod(a + kPi / 2, kPi);
  if (a < 0) a += kPi;
  return a - kPi / 2;
}

}  // namespace mcil::sim
