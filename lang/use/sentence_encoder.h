// pretrained sentence encoders (TransferLangLfP): text -> a fixed, frozen embedding.
// an encoder is opened from its model directory (files fetched at set-up by
// deploy/fetch-encoder.sh; nothing is downloaded at run time) and wrapped in a cache so that each
// distinct instruction is embedded once (in memory, and on disk keyed by encoder id + text).
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace mcil {

class SentenceEncoder {
 public:
  virtual ~SentenceEncoder() = default;
  virtual int dim() const = 0;
  // the kind of encoder, e.g. "use-lite".
  virtual std::string name() const = 0;
  // name + version + checksum of the weights: equal ids give equal embeddings (the cache key).
  virtual std::string id() const = 0;
  // writes the embedding of utf-8 `text` to out[0 .. dim()). thread-safe.
  virtual void encode(std::string_view text, float* out) = 0;
};

// the directory the encoder is fetched into: $MCIL_ENCODER_DIR if set, else data/encoders/use-lite.
std::string default_encoder_dir();

// opens the encoder stored in `model_dir`, recognised by its files (today: the Universal Sentence
// Encoder lite, TF.js graph model.json + shards + vocab.json). throws std::runtime_error naming the
// missing, damaged or unrecognised file.
std::unique_ptr<SentenceEncoder> open_sentence_encoder(const std::string& model_dir);

// a cache in front of an encoder: memory always, plus an optional file. the file (format
// "MCILEMB", version 1, crc32-checked) belongs to one encoder id; a file for another id, or a
// damaged one, is reported and ignored (rebuilt on save), never trusted.
class CachedSentenceEncoder : public SentenceEncoder {
 public:
  explicit CachedSentenceEncoder(std::unique_ptr<SentenceEncoder> inner, std::string cache_file = "");
  ~CachedSentenceEncoder() override;  // saves if there are new entries (errors are logged)

  int dim() const override { return inner_->dim(); }
  std::string name() const override { return inner_->name(); }
  std::string id() const override { return id_; }
  void encode(std::string_view text, float* out) override;

  // writes the cache file atomically (no-op without a file). throws IoError naming it.
  void save();
  size_t size() const;
  int64_t hits() const { return hits_; }
  int64_t misses() const { return misses_; }
  SentenceEncoder& inner() { return *inner_; }

 private:
  void load();
  std::unique_ptr<SentenceEncoder> inner_;
  std::string file_, id_;
  mutable std::mutex mu_;
  // lookups by string_view without building a std::string (transparent hash).
  struct Hash {
    using is_transparent = void;
    size_t operator()(std::string_view s) const { return std::hash<std::string_view>{}(s); }
  };
  std::unordered_map<std::string, std::vector<float>, Hash, std::equal_to<>> map_;  // text -> embedding [dim]
  int64_t hits_ = 0, misses_ = 0;
  bool dirty_ = false;
};

// cosine similarity of two vectors of length n.
float cosine(const float* a, const float* b, int n);

}  // namespace mcil
