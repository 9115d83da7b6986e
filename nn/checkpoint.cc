#include "nn/checkpoint.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <string_view>
#include <vector>

#include "common/atomic_file.h"
#include "common/checksum.h"
#include "proto/checkpoint.pb.h"

namespace mcil::nn {

namespace {
// where element i of a buffer laid out as `p`'s tensors falls: "tensor "name" element k".
std::string element_name(const Params& p, size_t i) {
  for (const auto& t : p.tensors())
    if (i >= t.offset && i < t.offset + t.size)
      return "tensor \"" + t.name + "\" element " + std::to_string(i - t.offset);
  return "alignment padding element " + std::to_string(i);
}

// "tensor "name" element k is nan" for the first non-finite of the p.size() floats at `bytes`
// (a byte buffer, so read with memcpy); "" if all are finite.
std::string first_non_finite(const Params& p, const char* bytes) {
  for (size_t i = 0; i < p.size(); ++i) {
    float v;
    std::memcpy(&v, bytes + i * sizeof(float), sizeof v);
    if (!std::isfinite(v)) return element_name(p, i) + " is " + std::to_string(v);
  }
  return "";
}

// what a payload buffer holds, for error messages; a payload is the parameters, then Adam's m
// and v if present, then the average if present (buffers_of).
enum Buffer { kValues, kAdamM, kAdamV, kAverage };
constexpr const char* kBufferWhat[4] = {"", "optimizer state (m) of ", "optimizer state (v) of ",
                                        "averaged values of "};
std::vector<Buffer> buffers_of(bool adam, bool average) {
  std::vector<Buffer> b{kValues};
  if (adam) b.insert(b.end(), {kAdamM, kAdamV});
  if (average) b.push_back(kAverage);
  return b;
}

constexpr char kMagic[8] = {'M', 'C', 'I', 'L', 'C', 'K', 'P', 'T'};
constexpr size_t kPrefix = sizeof(kMagic) + 2 * sizeof(uint32_t);

std::string shape_str(const std::vector<int64_t>& s) {
  std::ostringstream os;
  os << "[";
  for (size_t i = 0; i < s.size(); i++) os << (i ? "," : "") << s[i];
  os << "]";
  return os.str();
}

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw CheckpointError("checkpoint " + path + ": " + what);
}

void put_u32(std::string& out, uint32_t v) {
  char b[4];
  std::memcpy(b, &v, 4);  // little-endian hosts only (x86/arm64)
  out.append(b, 4);
}
uint32_t get_u32(const char* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}
}  // namespace

void save_checkpoint(const std::string& path, const Params& params, const Adam* adam, const CheckpointState& state,
                     const float* average) {
  if (!params.allocated()) fail(path, "save_checkpoint: params are not allocated");
  const size_t n = params.size();
  if (adam && adam->size() != n)
    fail(path, "save_checkpoint: optimizer has " + std::to_string(adam->size()) + " values but params have " +
                   std::to_string(n));
  const size_t bytes = n * sizeof(float);
  const std::vector<Buffer> buffers = buffers_of(adam != nullptr, average != nullptr);
  std::string payload;
  payload.resize(bytes * buffers.size());
  for (size_t k = 0; k < buffers.size(); ++k) {
    const float* from = buffers[k] == kValues  ? params.value()
                        : buffers[k] == kAdamM ? adam->m()
                        : buffers[k] == kAdamV ? adam->v()
                                               : average;
    std::memcpy(payload.data() + k * bytes, from, bytes);
  }

  proto::CheckpointHeader h;
  h.set_version(average ? kCheckpointVersion : 1);  // a file without an average reads in older builds too
  h.set_dtype("float32");
  h.set_num_values(n);
  for (const auto& t : params.tensors()) {
    auto* pt = h.add_tensors();
    pt->set_name(t.name);
    for (int64_t d : t.shape) pt->add_shape(d);
    pt->set_offset(t.offset);
  }
  h.set_step(state.step);
  h.set_has_adam(adam != nullptr);
  h.set_has_average(average != nullptr);
  if (adam) {
    h.set_adam_t(adam->t());
    h.set_adam_lr(adam->config().lr);
    h.set_adam_beta1(adam->config().beta1);
    h.set_adam_beta2(adam->config().beta2);
    h.set_adam_eps(adam->config().eps);
  }
  h.set_payload_bytes(payload.size());
  h.set_payload_crc32(crc32(payload));
  for (const auto& [k, v] : state.extra) {
    auto* e = h.add_extra();
    e->set_key(k);
    e->set_value(v);
  }
  std::string header;
  if (!h.SerializeToString(&header)) fail(path, "could not serialize the header");

  std::string file;
  file.reserve(kPrefix + header.size() + payload.size());
  file.append(kMagic, sizeof kMagic);
  put_u32(file, static_cast<uint32_t>(header.size()));
  put_u32(file, crc32(header));
  file += header;
  file += payload;
  write_file_atomic(path, file);
}

namespace {
// the file's bytes; a read error as a CheckpointError naming the path.
std::string read_checkpoint_file(const std::string& path) {
  try {
    return read_file(path);
  } catch (const IoError& e) {
    throw CheckpointError(std::string("checkpoint: ") + e.what());
  }
}

// the checks that need no model: magic, header length and checksum, version, dtype, payload size
// and checksum. fills `h`; returns the payload (a view into `file`).
std::string_view check_file(const std::string& path, const std::string& file, proto::CheckpointHeader& h) {
  if (file.size() < kPrefix || std::memcmp(file.data(), kMagic, sizeof kMagic) != 0)
    fail(path, "not a checkpoint (bad magic or shorter than its prefix)");
  const uint32_t hlen = get_u32(file.data() + 8), hcrc = get_u32(file.data() + 12);
  if (file.size() - kPrefix < hlen)
    fail(path,
         "truncated: header of " + std::to_string(hlen) + " bytes, file has " + std::to_string(file.size()) + " bytes");
  std::string_view header(file.data() + kPrefix, hlen);
  if (crc32(header) != hcrc) fail(path, "header checksum mismatch (file is damaged)");
  if (!h.ParseFromArray(header.data(), static_cast<int>(header.size()))) fail(path, "header does not parse");
  if (h.version() < 1 || h.version() > kCheckpointVersion)
    fail(path, "unknown checkpoint version " + std::to_string(h.version()) + " (this build reads 1 to " +
                   std::to_string(kCheckpointVersion) + ")");
  if (h.version() < 2 && h.has_average()) fail(path, "a version-1 header names averaged values");
  if (h.dtype() != "float32") fail(path, "unsupported dtype \"" + h.dtype() + "\"");
  std::string_view payload(file.data() + kPrefix + hlen, file.size() - kPrefix - hlen);
  if (payload.size() != h.payload_bytes())
    fail(path, "truncated payload: expected " + std::to_string(h.payload_bytes()) + " bytes, found " +
                   std::to_string(payload.size()));
  if (crc32(payload) != h.payload_crc32()) fail(path, "payload checksum mismatch (file is damaged)");
  return payload;
}

// what element i of a payload array is by the file's own tensor table ("tensor "name" element k"),
// for verify_checkpoint's messages; the table is not trusted: sizes saturate, no match is fine.
std::string file_element_name(const proto::CheckpointHeader& h, uint64_t i) {
  constexpr uint64_t kMax = std::numeric_limits<uint64_t>::max();
  for (const auto& t : h.tensors()) {
    uint64_t size = 1;
    for (int64_t d : t.shape()) size = d <= 0 ? uint64_t{0} : (size > kMax / uint64_t(d) ? kMax : size * uint64_t(d));
    if (i >= t.offset() && i - t.offset() < size)
      return "tensor \"" + t.name() + "\" element " + std::to_string(i - t.offset());
  }
  return "value " + std::to_string(i);
}

CheckpointState state_of(const proto::CheckpointHeader& h) {
  CheckpointState st;
  st.step = h.step();
  for (const auto& e : h.extra()) st.extra[e.key()] = e.value();
  st.has_average = h.has_average();
  return st;
}
}  // namespace

CheckpointState load_checkpoint(const std::string& path, Params& params, Adam* adam, std::vector<float>* average) {
  if (!params.allocated()) fail(path, "load_checkpoint: params are not allocated");
  const std::string file = read_checkpoint_file(path);
  proto::CheckpointHeader h;
  const std::string_view payload = check_file(path, file, h);

  // tensors: same names, shapes and offsets as the registered params.
  std::ostringstream diff;
  int ndiff = 0;
  auto note = [&](const std::string& s) {
    if (ndiff++ < 8) diff << "\n  " << s;
  };
  std::vector<bool> seen(params.count(), false);
  for (const auto& pt : h.tensors()) {
    int id = params.find(pt.name());
    std::vector<int64_t> shape(pt.shape().begin(), pt.shape().end());
    if (id < 0) {
      note("tensor \"" + pt.name() + "\" " + shape_str(shape) + " is in the file but not in the model");
      continue;
    }
    seen[id] = true;
    const auto& t = params.info(id);
    if (t.shape != shape)
      note("tensor \"" + pt.name() + "\": file has shape " + shape_str(shape) + ", model has " + shape_str(t.shape));
    else if (t.offset != pt.offset())
      note("tensor \"" + pt.name() + "\": file offset " + std::to_string(pt.offset()) + ", model offset " +
           std::to_string(t.offset) + " (tensors registered in another order)");
  }
  for (int i = 0; i < params.count(); i++)
    if (!seen[i])
      note("tensor \"" + params.info(i).name + "\" " + shape_str(params.info(i).shape) +
           " is in the model but not in the file");
  if (ndiff)
    throw CheckpointMismatch("checkpoint " + path + ": " + std::to_string(ndiff) +
                             " tensor mismatch(es) with the model:" + diff.str() + (ndiff > 8 ? "\n  ..." : ""));
  const size_t n = params.size();
  if (h.num_values() != n)
    throw CheckpointMismatch("checkpoint " + path + ": file has " + std::to_string(h.num_values()) +
                             " values, model has " + std::to_string(n));
  const size_t bytes = n * sizeof(float);
  const std::vector<Buffer> buffers = buffers_of(h.has_adam(), h.has_average());
  if (h.payload_bytes() != bytes * buffers.size())
    fail(path, "payload size " + std::to_string(h.payload_bytes()) + " does not match " + std::to_string(n) +
                   " values" + (h.has_adam() ? " with optimizer state" : "") +
                   (h.has_average() ? " and an average" : ""));
  if (adam && !h.has_adam()) fail(path, "no optimizer state in the file, but one was asked for");
  if (adam && adam->size() != n)
    fail(path, "optimizer has " + std::to_string(adam->size()) + " values, model has " + std::to_string(n));

  for (size_t k = 0; k < buffers.size(); ++k)
    if (std::string bad = first_non_finite(params, payload.data() + k * bytes); !bad.empty())
      fail(path, kBufferWhat[buffers[k]] + bad + ": non-finite values are never loaded");

  // all checks passed: now modify (the allocation first, so that nothing is half-loaded).
  if (average) average->resize(h.has_average() ? n : 0);
  for (size_t k = 0; k < buffers.size(); ++k) {
    const char* from = payload.data() + k * bytes;
    if (buffers[k] == kValues) std::memcpy(params.value(), from, bytes);
    if (buffers[k] == kAdamM && adam) std::memcpy(adam->m(), from, bytes);
    if (buffers[k] == kAdamV && adam) std::memcpy(adam->v(), from, bytes);
    if (buffers[k] == kAverage && average) std::memcpy(average->data(), from, bytes);
  }
  if (adam) adam->set_t(h.adam_t());
  return state_of(h);
}

CheckpointState verify_checkpoint(const std::string& path) {
  const std::string file = read_checkpoint_file(path);
  proto::CheckpointHeader h;
  const std::string_view payload = check_file(path, file, h);
  // by division: a crafted num_values times 16 could wrap around to the payload's size
  const std::vector<Buffer> buffers = buffers_of(h.has_adam(), h.has_average());
  const uint64_t per_value = uint64_t(buffers.size()) * sizeof(float);
  if (h.payload_bytes() % per_value != 0 || h.payload_bytes() / per_value != h.num_values())
    fail(path, "payload of " + std::to_string(h.payload_bytes()) + " bytes does not hold " +
                   std::to_string(h.num_values()) + " values" + (h.has_adam() ? " with optimizer state" : "") +
                   (h.has_average() ? " and an average" : ""));
  const uint64_t n = h.num_values();
  for (size_t k = 0; k < buffers.size(); ++k)
    for (uint64_t i = 0; i < n; ++i) {
      float v;
      std::memcpy(&v, payload.data() + (uint64_t(k) * n + i) * sizeof(float), sizeof v);
      if (!std::isfinite(v))
        fail(path, kBufferWhat[buffers[k]] + file_element_name(h, i) + " is " + std::to_string(v) +
                       ": non-finite values are never loaded");
    }
  return state_of(h);
}

void check_finite(const std::string& path, const Params& params, const Adam* adam, const float* average) {
  const bool moments = adam && adam->size() == params.size();
  const float* buffers[4] = {params.value(), moments ? adam->m() : nullptr, moments ? adam->v() : nullptr, average};
  for (int k = 0; k < 4; ++k)
    if (buffers[k])
      if (std::string bad = first_non_finite(params, reinterpret_cast<const char*>(buffers[k])); !bad.empty())
        fail(path, kBufferWhat[k] + bad + ": non-finite values are never saved or loaded");
}

}  // namespace mcil::nn
