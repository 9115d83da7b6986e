#include "lang/use/sentence_encoder.h"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include "common/atomic_file.h"
#include "common/checksum.h"
#include "common/log.h"
#include "lang/use/use_lite.h"

namespace mcil {
namespace {

// cache file: "MCILEMB\0", u32 version, u32 dim, u32 id length, id, u64 count,
// count x (u32 text length, text, f32[dim]), u32 crc32 of all bytes before it. little-endian.
constexpr char kMagic[8] = {'M', 'C', 'I', 'L', 'E', 'M', 'B', 0};
constexpr uint32_t kVersion = 1;

template <class T>
void put(std::string& s, T v) {
  s.append(reinterpret_cast<const char*>(&v), sizeof v);
}

struct Reader {
  std::string_view b;
  size_t pos = 0;
  template <class T>
  bool get(T& v) {
    if (pos + sizeof v > b.size()) return false;
    std::memcpy(&v, b.data() + pos, sizeof v);
    pos += sizeof v;
    return true;
  }
  bool bytes(size_t n, std::string_view& out) {
    if (pos + n > b.size()) return false;
    out = b.substr(pos, n);
    pos += n;
    return true;
  }
};

}  // namespace

std::string default_encoder_dir() {
  const char* e = std::getenv("MCIL_ENCODER_DIR");
  return e && *e ? std::string(e) : std::string("data/encoders/use-lite");
}

std::unique_ptr<SentenceEncoder> open_sentence_encoder(const std::string& model_dir) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(model_dir))
    throw std::runtime_error(
        "sentence-encoder model directory " + model_dir +
        " does not exist; run deploy/fetch-encoder.sh (or pass the directory that holds model.json)");
  // one kind today; a new encoder adds a test on its files here.
  if (fs::exists(model_dir + "/model.json") || fs::exists(model_dir + "/vocab.json"))
    return std::make_unique<use::UseLiteEncoder>(model_dir);
  throw std::runtime_error(
      "sentence-encoder model directory " + model_dir +
      ": no known encoder (expected model.json + vocab.json of the Universal Sentence Encoder lite)");
}

float cosine(const float* a, const float* b, int n) {
  double ab = 0, aa = 0, bb = 0;
  for (int i = 0; i < n; ++i) {
    ab += double(a[i]) * b[i];
    aa += double(a[i]) * a[i];
    bb += double(b[i]) * b[i];
  }
  return aa > 0 && bb > 0 ? float(ab / std::sqrt(aa * bb)) : 0.0f;
}

CachedSentenceEncoder::CachedSentenceEncoder(std::unique_ptr<SentenceEncoder> inner, std::string cache_file)
    : inner_(std::move(inner)), file_(std::move(cache_file)) {
  if (!inner_) throw std::invalid_argument("CachedSentenceEncoder: no encoder");
  id_ = inner_->id();
  if (!file_.empty()) load();
}

CachedSentenceEncoder::~CachedSentenceEncoder() {
  try {
    save();
  } catch (const std::exception& e) {
    MCIL_LOG(error) << "embedding cache not saved: " << e.what();
  }
}

void CachedSentenceEncoder::load() {
  if (!std::filesystem::exists(file_)) return;
  const std::string b = read_file(file_);
  auto bad = [&](const std::string& why) {
    MCIL_LOG(warn) << "embedding cache " << file_ << " ignored: " << why << " (it will be rewritten)";
    map_.clear();
  };
  if (b.size() < sizeof kMagic + 4 || std::memcmp(b.data(), kMagic, sizeof kMagic) != 0)
    return bad("not an MCILEMB file");
  uint32_t stored_crc;
  std::memcpy(&stored_crc, b.data() + b.size() - 4, 4);
  if (crc32(b.data(), b.size() - 4) != stored_crc) return bad("checksum mismatch (damaged or truncated)");
  Reader r{std::string_view(b).substr(0, b.size() - 4), sizeof kMagic};
  uint32_t version = 0, dim = 0, id_len = 0;
  uint64_t count = 0;
  std::string_view id;
  if (!r.get(version) || version != kVersion) return bad("format version " + std::to_string(version) + ", expected 1");
  if (!r.get(dim) || !r.get(id_len) || !r.bytes(id_len, id) || !r.get(count)) return bad("truncated header");
  if (id != id_) return bad("made by encoder '" + std::string(id) + "', not '" + id_ + "'");
  if (int(dim) != inner_->dim()) return bad("dimension " + std::to_string(dim));
  for (uint64_t i = 0; i < count; ++i) {
    uint32_t n = 0;
    std::string_view text, vec;
    if (!r.get(n) || !r.bytes(n, text) || !r.bytes(size_t(dim) * 4, vec)) return bad("truncated record");
    std::vector<float> v(dim);
    std::memcpy(v.data(), vec.data(), vec.size());
    map_[std::string(text)] = std::move(v);
  }
  if (r.pos != r.b.size()) return bad("trailing bytes");
}

void CachedSentenceEncoder::save() {
  std::lock_guard<std::mutex> lock(mu_);
  if (file_.empty() || !dirty_) return;
  std::string s(kMagic, sizeof kMagic);
  put(s, kVersion);
  put(s, uint32_t(inner_->dim()));
  put(s, uint32_t(id_.size()));
  s += id_;
  put(s, uint64_t(map_.size()));
  for (const auto& [text, v] : map_) {
    put(s, uint32_t(text.size()));
    s += text;
    s.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(float));
  }
  put(s, crc32(s));
  write_file_atomic(file_, s);
  dirty_ = false;
}

size_t CachedSentenceEncoder::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return map_.size();
}

void CachedSentenceEncoder::encode(std::string_view text, float* out) {
  const int d = inner_->dim();
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = map_.find(text);
    if (it != map_.end()) {
      std::memcpy(out, it->second.data(), size_t(d) * sizeof(float));
      ++hits_;
      return;
    }
  }
  inner_->encode(text, out);  // outside the lock: encoders are thread-safe themselves
  std::lock_guard<std::mutex> lock(mu_);
  map_.insert_or_assign(std::string(text), std::vector<float>(out, out + d));
  ++misses_;
  dirty_ = true;
}

}  // namespace mcil
