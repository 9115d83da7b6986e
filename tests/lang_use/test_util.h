// helpers shared by the lang/use tests: fixture paths, golden-file decoding, temp dirs.
#pragma once
#include <string>
#include <vector>

namespace mcil::use::testing {

std::string source_path(const std::string& rel);  // MCIL_SOURCE_DIR/rel
// the fetched model directory, or "" if it is absent (tests then GTEST_SKIP with kNoModel).
std::string model_dir_or_empty();
inline const char* kNoModel =
    "data/encoders/use-lite is absent: run deploy/fetch-encoder.sh to enable the encoder tests";

struct GoldenItem {
  std::string text;
  std::vector<int> ids;
  std::vector<float> vec;  // [512], dequantized
};
std::vector<GoldenItem> load_golden(const std::string& path);  // tests/lang_use/golden.json

// a fresh empty directory under the system temp dir, removed by the destructor.
struct TempDir {
  TempDir();
  ~TempDir();
  std::string path;
};

}  // namespace mcil::use::testing
