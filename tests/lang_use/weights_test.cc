// the TF.js weights reader on small synthetic models written here (no download needed).
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>

#include "common/atomic_file.h"
#include "lang/use/tfjs_weights.h"
#include "tests/lang_use/test_util.h"

namespace mcil::use {
namespace {

// model.json with a [2,3] float32 "w" and a scalar int32 "n" split over two shards.
constexpr const char* kModel = R"({"modelTopology": {}, "weightsManifest": [{"paths": ["s1", "s2"], "weights": [
  {"name": "w", "shape": [2, 3], "dtype": "float32"}, {"name": "n", "shape": [], "dtype": "int32"}]}]})";

std::string bytes_of(const float* f, size_t n) { return std::string(reinterpret_cast<const char*>(f), n * 4); }

void write_model(const std::string& dir, const std::string& model, size_t cut = 16) {
  const float w[6] = {1, 2, 3, 4, 5, 6};
  const int32_t n = 128;
  std::string all = bytes_of(w, 6) + std::string(reinterpret_cast<const char*>(&n), 4);  // 28 bytes
  write_file_atomic(dir + "/model.json", model);
  write_file_atomic(dir + "/s1", all.substr(0, cut));
  write_file_atomic(dir + "/s2", all.substr(cut));
}

void expect_error(const std::string& dir, const std::string& file, const std::string& words) {
  try {
    read_tfjs_weights(dir);
    FAIL() << "accepted a bad " << file;
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(dir + "/" + file), std::string::npos) << m;
    EXPECT_NE(m.find(words), std::string::npos) << m;
  }
}

TEST(TfjsWeights, ReadsTensorsAcrossShards) {
  testing::TempDir d;
  write_model(d.path, kModel);
  const TfjsWeights w = read_tfjs_weights(d.path);
  EXPECT_EQ(w.f32("w", {2, 3}), (std::vector<float>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(w.tensors.at("n").i32, (std::vector<int32_t>{128}));
  EXPECT_EQ(w.file_crc.size(), 3u);
  EXPECT_THROW(w.f32("w", {3, 2}), std::runtime_error);  // wrong shape
  EXPECT_THROW(w.f32("nope", {1}), std::runtime_error);
  try {
    w.f32("w", {6});
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("float32[2,3]"), std::string::npos) << e.what();
  }
}

TEST(TfjsWeights, BadFilesAreNamed) {
  testing::TempDir d;
  write_model(d.path, kModel);
  std::filesystem::remove(d.path + "/s2");
  expect_error(d.path, "s2", "cannot read");

  write_model(d.path, kModel);
  write_file_atomic(d.path + "/s2", "xx");  // truncated
  expect_error(d.path, "s2", "too short");

  write_model(d.path, kModel);
  write_file_atomic(d.path + "/s2", read_file(d.path + "/s2") + "junk");
  expect_error(d.path, "s2", "too long");

  write_model(d.path, "{\"weightsManifest\": [");
  expect_error(d.path, "model.json", "not valid JSON");

  write_model(d.path, "{\"modelTopology\": {}}");
  expect_error(d.path, "model.json", "weightsManifest");

  std::string quantized = kModel;
  quantized.replace(quantized.find("\"dtype\": \"float32\"}"), 19,
                    "\"dtype\": \"float32\", \"quantization\": {\"dtype\": \"uint8\"}}");
  write_model(d.path, quantized);
  expect_error(d.path, "model.json", "quantized");

  std::string f64 = kModel;
  f64.replace(f64.find("float32"), 7, "float64");
  write_model(d.path, f64);
  expect_error(d.path, "model.json", "unsupported dtype");

  std::filesystem::remove(d.path + "/model.json");
  expect_error(d.path, "model.json", "cannot read");
}

}  // namespace
}  // namespace mcil::use
