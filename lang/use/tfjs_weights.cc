#include "lang/use/tfjs_weights.h"

#include <cstring>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "common/atomic_file.h"
#include "common/checksum.h"

namespace mcil::use {
namespace {

std::string shape_str(const std::vector<int64_t>& s) {
  std::string o = "[";
  for (size_t i = 0; i < s.size(); ++i) o += (i ? "," : "") + std::to_string(s[i]);
  return o + "]";
}

[[noreturn]] void fail(const std::string& file, const std::string& msg) {
  throw std::runtime_error("sentence-encoder model file " + file + ": " + msg);
}

// the element count of `shape`, or -1 if more than `max` elements: a crafted shape neither
// overflows the product nor allocates beyond the bytes there are.
int64_t elements_up_to(const std::vector<int64_t>& shape, uint64_t max) {
  for (int64_t d : shape)
    if (d == 0) return 0;
  uint64_t n = 1;
  for (int64_t d : shape) {
    if (uint64_t(d) > max / n) return -1;
    n *= uint64_t(d);
  }
  return n <= max ? int64_t(n) : -1;  // a scalar (empty shape) is 1 element, also when max is 0
}

std::string read_or_fail(const std::string& path) {
  try {
    return read_file(path);
  } catch (const std::exception& e) {
    fail(path, std::string("cannot read (") + e.what() + "); run deploy/fetch-encoder.sh");
  }
}

}  // namespace

int64_t TfjsTensor::size() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

const std::vector<float>& TfjsWeights::f32(const std::string& name, const std::vector<int64_t>& shape) const {
  auto it = tensors.find(name);
  if (it == tensors.end()) fail(model_json, "has no weight '" + name + "' (not the Universal Sentence Encoder lite?)");
  if (it->second.dtype != "float32" || it->second.shape != shape)
    fail(model_json, "weight '" + name + "' is " + it->second.dtype + shape_str(it->second.shape) +
                         ", expected float32" + shape_str(shape));
  return it->second.f32;
}

TfjsWeights read_tfjs_weights(const std::string& dir) {
  TfjsWeights w;
  w.model_json = dir + "/model.json";
  const std::string text = read_or_fail(w.model_json);
  w.crc = crc32(text);
  w.file_crc["model.json"] = w.crc;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const std::exception& e) {
    fail(w.model_json, std::string("not valid JSON (") + e.what() + ")");
  }
  if (!j.is_object() || !j.contains("weightsManifest") || !j["weightsManifest"].is_array())
    fail(w.model_json, "has no weightsManifest array (not a TensorFlow.js model)");

  for (const auto& group : j["weightsManifest"]) {
    if (!group.is_object() || !group.contains("paths") || !group.contains("weights") || !group["paths"].is_array() ||
        !group["weights"].is_array())
      fail(w.model_json, "a weightsManifest group lacks paths or weights");
    // the group's shards are one byte stream cut into files.
    std::string bytes;
    std::string last_shard;
    std::vector<std::pair<std::string, size_t>> shard_ends;  // file, end offset in `bytes`
    for (const auto& p : group["paths"]) {
      if (!p.is_string()) fail(w.model_json, "a shard path is not a string");
      const std::string shard = dir + "/" + p.get<std::string>();
      const std::string b = read_or_fail(shard);
      w.crc = crc32(b, w.crc);
      w.file_crc[p.get<std::string>()] = crc32(b);
      bytes += b;
      shard_ends.emplace_back(shard, bytes.size());
    }
    auto shard_at = [&](size_t off) {
      for (const auto& [f, end] : shard_ends)
        if (off < end) return f;
      return shard_ends.empty() ? w.model_json : shard_ends.back().first;
    };
    size_t off = 0;
    for (const auto& spec : group["weights"]) {
      if (!spec.is_object() || !spec.contains("name") || !spec.contains("shape") || !spec.contains("dtype"))
        fail(w.model_json, "a weight spec lacks name, shape or dtype");
      if (!spec["name"].is_string() || !spec["dtype"].is_string() || !spec["shape"].is_array())
        fail(w.model_json, "a weight spec's name, dtype or shape has the wrong JSON type");
      if (spec.contains("quantization")) fail(w.model_json, "quantized weights are not supported");
      TfjsTensor t;
      const std::string name = spec["name"].get<std::string>();
      t.dtype = spec["dtype"].get<std::string>();
      for (const auto& d : spec["shape"]) {
        if (!d.is_number_integer() || d.get<int64_t>() < 0) fail(w.model_json, "weight '" + name + "' has a bad shape");
        t.shape.push_back(d.get<int64_t>());
      }
      if (t.dtype != "float32" && t.dtype != "int32")
        fail(w.model_json, "weight '" + name + "' has unsupported dtype " + t.dtype);
      const int64_t count = elements_up_to(t.shape, (bytes.size() - off) / 4);
      if (count < 0)
        fail(shard_at(bytes.size() ? bytes.size() - 1 : 0),
             "too short: weight '" + name + "' of shape " + shape_str(t.shape) + " needs more than the " +
                 std::to_string(bytes.size() - off) + " bytes left of the shard group, which has " +
                 std::to_string(bytes.size()) + " (truncated download?)");
      const size_t nbytes = size_t(count) * 4;
      // shards are little-endian, as is every machine mcil runs on.
      if (t.dtype == "float32") {
        t.f32.resize(size_t(count));
        std::memcpy(t.f32.data(), bytes.data() + off, nbytes);
      } else {
        t.i32.resize(size_t(count));
        std::memcpy(t.i32.data(), bytes.data() + off, nbytes);
      }
      off += nbytes;
      w.tensors[name] = std::move(t);
    }
    if (off != bytes.size())
      fail(shard_at(bytes.size() - 1), "too long: the shard group has " + std::to_string(bytes.size()) +
                                           " bytes but the manifest describes " + std::to_string(off));
  }
  return w;
}

}  // namespace mcil::use
