// PNG files through libpng, for looking at frames.
#pragma once
#include <cstdint>
#include <string>

namespace mcil::collect {
// writes an 8-bit RGB image (rgb: [h][w][3], row 0 at the top); throws IoError naming the path.
void write_png(const std::string& path, const uint8_t* rgb, int w, int h);
}  // namespace mcil::collect
