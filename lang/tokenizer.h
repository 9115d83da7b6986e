// subword tokenizer for the from-scratch language encoder: byte-level BPE learned from the
// training instructions, with hashed ids for out-of-training words (lang/README.md explains).
//
// ids: 0 = padding (never produced by encode); 1..256 = the raw bytes 0x00..0xff; 257.. = learned
// merges, in the order learned; the last oov_buckets() ids = out-of-vocabulary word buckets.
// text is normalized first: ASCII A-Z lowercased; whitespace separates words and is dropped;
// each ASCII punctuation character is its own piece; every other run of bytes is a word.
// a word the training text has is split by the merges (a leading space byte marks the word
// start, so " drawer" is one token). any other word (a synonym never trained on, a typo, another
// script, emoji, invalid UTF-8) becomes ONE bucket id, hash(word) mod oov_buckets(): ids the
// model never trained, so it can give them fresh random embeddings at test time as the paper
// does for out-of-distribution subwords. with oov_buckets() == 0 unknown words are split into
// merges and raw bytes instead (byte fallback), in chunks of kMaxPieceBytes.
// encode() keeps the first max_tokens() tokens and drops the rest (truncation); empty or
// whitespace-only text gives an empty sequence.
#pragma once
#include <cstdint>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace mcil::lang {

// a damaged, foreign or wrong-version vocabulary file, or a bad argument; says what and where.
struct TokenizerError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Tokenizer {
 public:
  static constexpr int32_t kPadId = 0;
  static constexpr int32_t kFirstByteId = 1;     // byte b has id 1 + b
  static constexpr int32_t kFirstMergeId = 257;  // merge k has id 257 + k
  static constexpr int kMinVocab = kFirstMergeId;
  static constexpr int kMaxPieceBytes = 32;
  static constexpr int kDefaultMaxTokens = 64;
  static constexpr int kMaxTokensLimit = 4096;  // max_tokens() is at most this: instructions are short
  static constexpr int kDefaultOovBuckets = 32;
  static constexpr uint32_t kFormatVersion = 1;

  Tokenizer();  // bytes only (no merges), max_tokens = kDefaultMaxTokens

  // learns merges over `corpus` until the vocabulary has `vocab_size` ids (pad + 256 bytes +
  // merges + oov_buckets) or no pair occurs twice; deterministic (ties go to the smallest id
  // pair). the corpus's words (up to kMaxPieceBytes long) are the known words. seen_in_training()
  // marks the ids the corpus uses. throws TokenizerError if vocab_size < 257 + oov_buckets,
  // max_tokens is not in 1..kMaxTokensLimit or oov_buckets < 0.
  static Tokenizer train(const std::vector<std::string>& corpus, int vocab_size, int max_tokens = kDefaultMaxTokens,
                         int oov_buckets = kDefaultOovBuckets);
  // trained on every training text of the phrasebook (task and non-task phrasings, decorations).
  static Tokenizer from_phrasebook(int vocab_size, int max_tokens = kDefaultMaxTokens,
                                   int oov_buckets = kDefaultOovBuckets);

  // a versioned, checksummed text file (format in tokenizer.cc); load() refuses damaged files,
  // naming the path and line.
  std::string serialize() const;
  static Tokenizer parse(std::string_view text, std::string_view origin);
  void save(const std::string& path) const;  // write_file_atomic
  static Tokenizer load(const std::string& path);

  std::vector<int32_t> encode(std::string_view text) const;
  // the same into `out` (cleared first), reusing its capacity: no allocation once warm.
  void encode_into(std::string_view text, std::vector<int32_t>* out) const;
  // the same into a fixed row of L ids (a batch slot): the first min(L, max_tokens()) tokens,
  // then pad ids to L. returns the number of real tokens (the mask length). no allocation.
  int encode_padded(std::string_view text, int32_t* out, int L) const;
  // the normalized text the ids stand for (word-start markers as spaces); pad ids are skipped.
  std::string decode(const std::vector<int32_t>& ids) const;
  // the bytes of one id ("" for pad); throws TokenizerError for an id out of range.
  const std::string& token_bytes(int32_t id) const;

  int vocab_size() const { return static_cast<int>(bytes_.size()); }  // ids are [0, vocab_size)
  int32_t pad_id() const { return kPadId; }
  int max_tokens() const { return max_tokens_; }
  int num_merges() const { return static_cast<int>(merges_.size()); }
  int oov_buckets() const { return oov_buckets_; }
  bool is_oov_bucket(int32_t id) const { return id >= kFirstMergeId + num_merges() && id < vocab_size(); }
  bool known_word(std::string_view lowercase_word) const { return words_.count(lowercase_word) > 0; }
  // false for ids the training corpus never produced (every oov bucket, bytes of other
  // scripts, unused merges) and for pad: the model gives these a fresh random embedding at
  // test time instead of a trained one (the paper's handling of out-of-distribution subwords).
  bool seen_in_training(int32_t id) const { return id >= 0 && id < vocab_size() && seen_[id]; }
  // crc32 of serialize(): a short identity for logs, checkpoints and messages.
  uint32_t fingerprint() const;

 private:
  void rebuild_tables();
  // writes at most `limit` ids of `text` to out; returns how many.
  int encode_raw(std::string_view text, int32_t* out, int limit) const;
  void encode_piece(const uint8_t* p, int n, bool word_start, int32_t* out, int* n_out, int limit) const;
  int max_tokens_ = kDefaultMaxTokens;
  int oov_buckets_ = 0;
  std::set<std::string, std::less<>> words_;         // known (training) words, lowercase
  std::vector<std::pair<int32_t, int32_t>> merges_;  // merge k joins (first, second) into id 257 + k
  std::vector<std::string> bytes_;                   // per id: the bytes it stands for
  std::vector<uint8_t> seen_;                        // per id: produced by the training corpus
  std::unordered_map<uint64_t, int32_t> rank_;       // (first << 32 | second) -> merge index
};

}  // namespace mcil::lang
