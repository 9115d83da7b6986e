#include "actors/collect/png.h"

#include <png.h>

#include <csetjmp>
#include <cstdio>
#include <vector>

#include "common/atomic_file.h"

namespace mcil::collect {

namespace {
void on_png_error(png_structp png, png_const_charp msg) {
  auto* why = static_cast<std::string*>(png_get_error_ptr(png));
  *why = msg;
  longjmp(png_jmpbuf(png), 1);
}
void append(png_structp png, png_bytep data, png_size_t n) {
  auto* out = static_cast<std::string*>(png_get_io_ptr(png));
  out->append(reinterpret_cast<const char*>(data), n);
}
void no_flush(png_structp) {}
}  // namespace

void write_png(const std::string& path, const uint8_t* rgb, int w, int h) {
  // encode to memory, then write_file_atomic: no half-written PNGs.
  std::string bytes, why;
  std::vector<png_bytep> rows(static_cast<size_t>(h));
  for (int y = 0; y < h; ++y) rows[y] = const_cast<png_bytep>(rgb + size_t(y) * w * 3);
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &why, on_png_error, nullptr);
  if (!png) throw IoError(path + ": cannot start the PNG encoder");
  png_infop info = png_create_info_struct(png);
  if (!info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    throw IoError(path + ": PNG encoding failed: " + why);
  }
  png_set_write_fn(png, &bytes, append, no_flush);
  png_set_IHDR(png, info, w, h, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  png_write_image(png, rows.data());
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  write_file_atomic(path, bytes);
}

}  // namespace mcil::collect
