// checksums for files and messages.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string_view>

namespace mcil {
// crc32 (zlib polynomial) of a byte range; `seed` chains calls over several ranges.
uint32_t crc32(const void* data, size_t n, uint32_t seed = 0);
inline uint32_t crc32(std::string_view s, uint32_t seed = 0) { return crc32(s.data(), s.size(), seed); }
}  // namespace mcil
