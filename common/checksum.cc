#include "common/checksum.h"

#include <zlib.h>

namespace mcil {
uint32_t crc32(const void* data, size_t n, uint32_t seed) {
  const auto* p = static_cast<const Bytef*>(data);
  uLong c = seed;
  // zlib takes uInt lengths; feed large buffers in pieces.
  while (n > 0) {
    const uInt chunk = n > (1u << 30) ? (1u << 30) : static_cast<uInt>(n);
    c = ::crc32(c, p, chunk);
    p += chunk;
    n -= chunk;
  }
  return static_cast<uint32_t>(c);
}
}  // namespace mcil
