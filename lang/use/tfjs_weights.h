// reader of a TensorFlow.js graph model's weights: model.json's weightsManifest + its binary shards.
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace mcil::use {

struct TfjsTensor {
  std::vector<int64_t> shape;
  std::string dtype;         // "float32" or "int32"
  std::vector<float> f32;    // float32 tensors
  std::vector<int32_t> i32;  // int32 tensors
  int64_t size() const;
};

struct TfjsWeights {
  std::string model_json;  // path, for messages
  std::map<std::string, TfjsTensor> tensors;
  uint32_t crc = 0;                          // crc32 over model.json and every shard, in manifest order
  std::map<std::string, uint32_t> file_crc;  // crc32 of each file read, by file name (no directory)

  // a float32 tensor of exactly `shape`; throws naming the tensor and model.json otherwise.
  const std::vector<float>& f32(const std::string& name, const std::vector<int64_t>& shape) const;
};

// reads `dir`/model.json and the shard files it lists (little-endian, concatenated in order).
// unquantized float32/int32 only. every failure (missing, unreadable, short, long, malformed
// file) throws std::runtime_error naming the file.
TfjsWeights read_tfjs_weights(const std::string& dir);

}  // namespace mcil::use
