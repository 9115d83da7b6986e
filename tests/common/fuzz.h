// damaged copies of a valid file for the readers' fuzz tests: fields set to crafted values,
// random truncations and random bit flips, from a fixed seed so that a failure reproduces.
#pragma once
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <string_view>
#include <vector>

namespace mcil::testing {

// values for a crafted offset, size or count field of a file of `file_size` bytes: small ones,
// ones around the file's size, the edges of 16- to 64-bit integers, and ones that wrap an
// offset + size sum back into the file (2^64 - 2^30 is such an offset).
inline std::vector<uint64_t> crafted_values(uint64_t file_size) {
  std::vector<uint64_t> v = {0, 1, 2, 7, 8, 63, 64, 65, 4096};
  for (uint64_t d : {0, 1, 8, 16, 24, 32, 64}) {
    v.push_back(file_size - d);  // (wraps around for d > file_size: worth trying too)
    v.push_back(file_size + d);
  }
  for (int bits : {16, 24, 30, 31, 32, 48, 62, 63, 64}) {
    const uint64_t p = bits == 64 ? 0 : uint64_t(1) << bits;  // 2^64 is 0 modulo 2^64
    for (uint64_t x : {p - 1, p, p + 1, p - (uint64_t(1) << 30), p + file_size}) v.push_back(x);
  }
  return v;
}

// `bytes` with the `width`-byte little-endian field at `at` set to the low bytes of `v`.
inline std::string with_field(std::string bytes, size_t at, size_t width, uint64_t v) {
  if (at + width <= bytes.size()) std::memcpy(bytes.data() + at, &v, width);
  return bytes;
}

// a randomly damaged copy of `good`: cut to a random length (one case in three), else 1 to 8
// bits flipped at random positions in [lo, hi) (the whole file by default).
inline std::string damaged(const std::string& good, std::mt19937_64& rng, size_t lo = 0,
                           size_t hi = std::string::npos) {
  if (good.empty()) return good;
  if (rng() % 3 == 0) return good.substr(0, rng() % good.size());
  hi = std::min(hi, good.size());
  if (lo >= hi) lo = 0;
  std::string b = good;
  const int flips = 1 + int(rng() % 8);
  for (int i = 0; i < flips; ++i) b[lo + rng() % (hi - lo)] ^= char(1 << (rng() % 8));
  return b;
}

// writes `bytes` to `path` without fsync or rename, so that a test goes through thousands a second.
inline void write_raw(const std::string& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), std::streamsize(bytes.size()));
}

}  // namespace mcil::testing
