#include "lang/tokenizer.h"

#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <map>

#include "common/atomic_file.h"
#include "common/checksum.h"
#include "lang/phrases.h"

namespace mcil::lang {
namespace {

bool is_space(uint8_t c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f'; }
// ASCII punctuation is a piece of its own; the apostrophe stays inside words ("don't").
bool is_punct(uint8_t c) {
  return c < 0x80 && c != '\'' &&
         ((c >= 0x21 && c <= 0x2f) || (c >= 0x3a && c <= 0x40) || (c >= 0x5b && c <= 0x60) || (c >= 0x7b && c <= 0x7e));
}
uint8_t lower(uint8_t c) { return (c >= 'A' && c <= 'Z') ? static_cast<uint8_t>(c - 'A' + 'a') : c; }
int32_t byte_id(uint8_t c) { return Tokenizer::kFirstByteId + c; }
uint64_t pair_key(int32_t a, int32_t b) { return (static_cast<uint64_t>(a) << 32) | static_cast<uint32_t>(b); }

// calls f(ptr, len, is_word) for each word and punctuation mark of `s`, in order; stops early
// when f returns false.
template <class F>
void for_each_piece(std::string_view s, F&& f) {
  const auto* p = reinterpret_cast<const uint8_t*>(s.data());
  const size_t n = s.size();
  size_t i = 0;
  while (i < n) {
    if (is_space(p[i])) {
      ++i;
    } else if (is_punct(p[i])) {
      if (!f(p + i, size_t{1}, false)) return;
      ++i;
    } else {
      size_t b = i;
      while (i < n && !is_space(p[i]) && !is_punct(p[i])) ++i;
      if (!f(p + b, i - b, true)) return;
    }
  }
}

uint64_t word_hash(const uint8_t* p, size_t n) {  // FNV-1a of the lowercased word
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) h = (h ^ lower(p[i])) * 1099511628211ull;
  return h;
}

}  // namespace

Tokenizer::Tokenizer() { rebuild_tables(); }

void Tokenizer::rebuild_tables() {
  bytes_.assign(kFirstMergeId + merges_.size() + oov_buckets_, std::string());
  for (int b = 0; b < 256; ++b) bytes_[byte_id(static_cast<uint8_t>(b))] = std::string(1, static_cast<char>(b));
  rank_.clear();
  for (size_t k = 0; k < merges_.size(); ++k) {
    auto [a, b] = merges_[k];
    bytes_[kFirstMergeId + k] = bytes_[a] + bytes_[b];
    rank_[pair_key(a, b)] = static_cast<int32_t>(k);
  }
  for (int k = 0; k < oov_buckets_; ++k) bytes_[kFirstMergeId + merges_.size() + k] = " <oov" + std::to_string(k) + ">";
  seen_.assign(bytes_.size(), 0);
}

void Tokenizer::encode_piece(const uint8_t* p, int n, bool word_start, int32_t* out, int* n_out, int limit) const {
  int32_t sym[kMaxPieceBytes + 1];  // the piece's symbols, merged in place
  int m = 0;
  if (word_start) sym[m++] = byte_id(' ');
  for (int i = 0; i < n; ++i) sym[m++] = byte_id(lower(p[i]));
  // apply the lowest-ranked (earliest learned) merge present until none applies: O(m^2), m <= 33.
  for (;;) {
    int best = -1;
    int32_t best_rank = INT32_MAX;
    for (int i = 0; i + 1 < m; ++i) {
      auto it = rank_.find(pair_key(sym[i], sym[i + 1]));
      if (it != rank_.end() && it->second < best_rank) best_rank = it->second, best = i;
    }
    if (best < 0) break;
    sym[best] = kFirstMergeId + best_rank;
    for (int i = best + 1; i + 1 < m; ++i) sym[i] = sym[i + 1];
    --m;
  }
  for (int i = 0; i < m && *n_out < limit; ++i) out[(*n_out)++] = sym[i];
}

int Tokenizer::encode_raw(std::string_view text, int32_t* out, int limit) const {
  int n_out = 0;
  if (limit <= 0) return 0;
  const int32_t first_oov = kFirstMergeId + num_merges();
  char low[kMaxPieceBytes];
  for_each_piece(text, [&](const uint8_t* p, size_t n, bool word) {
    if (!word) {
      encode_piece(p, 1, false, out, &n_out, limit);
      return n_out < limit;
    }
    bool known = n <= static_cast<size_t>(kMaxPieceBytes);
    if (known) {
      for (size_t i = 0; i < n; ++i) low[i] = static_cast<char>(lower(p[i]));
      known = words_.count(std::string_view(low, n)) > 0;
    }
    if (known || oov_buckets_ == 0) {
      // long unknown words (byte fallback) in chunks; only the first carries the word marker.
      for (size_t c = 0; c < n && n_out < limit; c += kMaxPieceBytes)
        encode_piece(p + c, static_cast<int>(std::min<size_t>(kMaxPieceBytes, n - c)), c == 0, out, &n_out, limit);
    } else {
      out[n_out++] = first_oov + static_cast<int32_t>(word_hash(p, n) % static_cast<uint64_t>(oov_buckets_));
    }
    return n_out < limit;  // truncation: later pieces are never looked at
  });
  return n_out;
}

void Tokenizer::encode_into(std::string_view text, std::vector<int32_t>* out) const {
  out->resize(static_cast<size_t>(max_tokens_));  // within capacity once warm
  out->resize(static_cast<size_t>(encode_raw(text, out->data(), max_tokens_)));
}

int Tokenizer::encode_padded(std::string_view text, int32_t* out, int L) const {
  if (L <= 0) return 0;
  const int n = encode_raw(text, out, std::min(L, max_tokens_));
  std::fill(out + n, out + L, kPadId);
  return n;
}

std::vector<int32_t> Tokenizer::encode(std::string_view text) const {
  std::vector<int32_t> out;
  encode_into(text, &out);
  return out;
}

std::string Tokenizer::decode(const std::vector<int32_t>& ids) const {
  std::string s;
  for (int32_t id : ids)
    if (id != kPadId) s += token_bytes(id);
  if (!s.empty() && s[0] == ' ') s.erase(0, 1);
  return s;
}

const std::string& Tokenizer::token_bytes(int32_t id) const {
  if (id < 0 || id >= vocab_size())
    throw TokenizerError("tokenizer: id " + std::to_string(id) + " outside the vocabulary [0, " +
                         std::to_string(vocab_size()) + ")");
  return bytes_[id];
}

Tokenizer Tokenizer::train(const std::vector<std::string>& corpus, int vocab_size, int max_tokens, int oov_buckets) {
  if (oov_buckets < 0) throw TokenizerError("tokenizer: oov_buckets must not be negative");
  if (vocab_size < kMinVocab + oov_buckets)
    throw TokenizerError("tokenizer: vocab_size " + std::to_string(vocab_size) + " is below " +
                         std::to_string(kMinVocab + oov_buckets) + " (padding + 256 bytes + " +
                         std::to_string(oov_buckets) + " oov buckets)");
  if (max_tokens < 1 || max_tokens > kMaxTokensLimit)
    throw TokenizerError("tokenizer: max_tokens must be in 1.." + std::to_string(kMaxTokensLimit));
  Tokenizer tok;
  tok.max_tokens_ = max_tokens;
  tok.oov_buckets_ = oov_buckets;
  // distinct pieces with their counts; std::map keeps the order (and so the result) fixed.
  std::map<std::vector<int32_t>, int64_t> pieces;
  for (const auto& s : corpus)
    for_each_piece(s, [&](const uint8_t* p, size_t n, bool word) {
      std::vector<int32_t> v;
      if (word) {
        if (n > static_cast<size_t>(kMaxPieceBytes)) return true;  // not a word people type
        v.push_back(byte_id(' '));
        std::string w;
        for (size_t i = 0; i < n; ++i) w.push_back(static_cast<char>(lower(p[i])));
        tok.words_.insert(w);
      }
      for (size_t i = 0; i < n; ++i) v.push_back(byte_id(lower(p[i])));
      ++pieces[v];
      return true;
    });
  std::vector<std::vector<int32_t>> words;
  std::vector<int64_t> counts;
  for (auto& [v, c] : pieces) words.push_back(v), counts.push_back(c);

  while (static_cast<int>(kFirstMergeId + tok.merges_.size()) + oov_buckets < vocab_size) {
    std::map<std::pair<int32_t, int32_t>, int64_t> pc;
    for (size_t w = 0; w < words.size(); ++w)
      for (size_t i = 0; i + 1 < words[w].size(); ++i) pc[{words[w][i], words[w][i + 1]}] += counts[w];
    std::pair<int32_t, int32_t> best{};
    int64_t best_c = 0;
    for (auto& [pr, c] : pc)
      if (c > best_c) best_c = c, best = pr;  // strict '>': ties keep the smallest pair
    if (best_c < 2) break;                    // a pair seen once teaches nothing general
    const int32_t id = kFirstMergeId + static_cast<int32_t>(tok.merges_.size());
    tok.merges_.push_back(best);
    for (auto& v : words) {
      size_t o = 0;
      for (size_t i = 0; i < v.size(); ++i) {
        if (i + 1 < v.size() && v[i] == best.first && v[i + 1] == best.second) {
          v[o++] = id;
          ++i;
        } else {
          v[o++] = v[i];
        }
      }
      v.resize(o);
    }
  }
  tok.rebuild_tables();
  // which ids the corpus itself uses (encoded as at test time, without truncation).
  std::vector<int32_t> ids;
  for (const auto& s : corpus) {
    ids.resize(2 * s.size() + 1);  // at most one token per byte plus one marker per word
    ids.resize(static_cast<size_t>(tok.encode_raw(s, ids.data(), static_cast<int>(ids.size()))));
    for (int32_t id : ids)
      if (!tok.is_oov_bucket(id)) tok.seen_[id] = 1;  // buckets stay unseen by definition
  }
  return tok;
}

Tokenizer Tokenizer::from_phrasebook(int vocab_size, int max_tokens, int oov_buckets) {
  const Phrasebook& b = Phrasebook::get();
  std::vector<std::string> corpus;
  for (int t = 0; t < sim::kNumTasks; ++t)
    for (auto& s : b.train(static_cast<sim::Task>(t))) corpus.push_back(s);
  for (auto l : kNonTaskLabels)
    for (auto& s : b.non_task(l)) corpus.push_back(s);
  // decorations: every word once is enough for them to be in the vocabulary.
  for (auto& w : b.train_words()) corpus.push_back(w);
  corpus.push_back(". , ! ' ? - :");  // punctuation the annotator types (annotator.cc, decorate)
  return train(corpus, vocab_size, max_tokens, oov_buckets);
}

// file format (text, one item a line):
//   mcil-tokenizer <version> byte-bpe
//   vocab_size <N>
//   max_tokens <T>
//   oov_buckets <K>
//   merges <M>
//   <first> <second>        M lines, merge k -> id 257 + k
//   words <W>
//   <word>                  W lines: the known (training) words, sorted
//   seen <N characters 0/1>
//   crc32 <8 hex digits>    crc32 of every byte before this line
std::string Tokenizer::serialize() const {
  std::string s = "mcil-tokenizer " + std::to_string(kFormatVersion) + " byte-bpe\n";
  s += "vocab_size " + std::to_string(vocab_size()) + "\n";
  s += "max_tokens " + std::to_string(max_tokens_) + "\n";
  s += "oov_buckets " + std::to_string(oov_buckets_) + "\n";
  s += "merges " + std::to_string(merges_.size()) + "\n";
  for (auto [a, b] : merges_) s += std::to_string(a) + " " + std::to_string(b) + "\n";
  s += "words " + std::to_string(words_.size()) + "\n";
  for (const auto& w : words_) s += w + "\n";
  s += "seen ";
  for (uint8_t v : seen_) s += v ? '1' : '0';
  s += "\n";
  char crc[32];
  std::snprintf(crc, sizeof crc, "crc32 %08" PRIx32 "\n", crc32(s));
  return s + crc;
}

uint32_t Tokenizer::fingerprint() const { return crc32(serialize()); }

Tokenizer Tokenizer::parse(std::string_view text, std::string_view origin) {
  const std::string where(origin);
  auto fail = [&](int line, const std::string& what) -> TokenizerError {
    return TokenizerError("tokenizer vocab " + where + (line > 0 ? ":" + std::to_string(line) : "") + ": " + what);
  };
  std::vector<std::string_view> lines;
  for (size_t b = 0; b < text.size();) {
    size_t e = text.find('\n', b);
    if (e == std::string_view::npos) throw fail(static_cast<int>(lines.size()) + 1, "truncated (no final newline)");
    lines.push_back(text.substr(b, e - b));
    b = e + 1;
  }
  if (lines.empty() || lines[0].substr(0, 15) != "mcil-tokenizer ")
    throw fail(
        1, "not a tokenizer vocabulary (expected 'mcil-tokenizer " + std::to_string(kFormatVersion) + " byte-bpe')");
  const std::string head = "mcil-tokenizer " + std::to_string(kFormatVersion) + " byte-bpe";
  if (lines[0] != head)
    throw fail(1, "unsupported format '" + std::string(lines[0]) + "' (this build reads '" + head + "')");
  // checksum first: a damaged file is reported as damaged, not as whatever field broke.
  const std::string_view last = lines.back();
  if (last.substr(0, 6) != "crc32 " || last.size() != 14)
    throw fail(static_cast<int>(lines.size()), "missing crc32 line");
  const size_t body = text.size() - last.size() - 1;
  uint32_t want = 0;
  if (std::sscanf(std::string(last.substr(6)).c_str(), "%8" SCNx32, &want) != 1)
    throw fail(static_cast<int>(lines.size()), "bad crc32 line");
  if (crc32(text.substr(0, body)) != want) throw fail(0, "checksum mismatch (the file is damaged)");

  auto field = [&](size_t i, std::string_view key) -> int64_t {
    if (i >= lines.size() || lines[i].substr(0, key.size() + 1) != std::string(key) + " ")
      throw fail(static_cast<int>(i) + 1, "expected '" + std::string(key) + " <number>'");
    const std::string v(lines[i].substr(key.size() + 1));
    char* end = nullptr;
    const long long x = std::strtoll(v.c_str(), &end, 10);
    if (v.empty() || *end != '\0' || x < 0) throw fail(static_cast<int>(i) + 1, "bad number '" + v + "'");
    return x;
  };
  const int64_t vocab = field(1, "vocab_size");
  const int64_t max_tokens = field(2, "max_tokens");
  const int64_t k_oov = field(3, "oov_buckets");
  const int64_t m = field(4, "merges");
  if (max_tokens < 1 || max_tokens > kMaxTokensLimit)
    throw fail(3, "max_tokens must be in 1.." + std::to_string(kMaxTokensLimit));
  // counts are bounded by the file before a sum or an allocation uses them: 'seen' has one
  // character per id, and each merge and word a line.
  const int64_t n_lines = static_cast<int64_t>(lines.size());
  if (vocab > static_cast<int64_t>(text.size()) || k_oov > vocab || m > n_lines)
    throw fail(0, "counts larger than the file itself (damaged)");
  if (vocab != kFirstMergeId + m + k_oov) throw fail(2, "vocab_size disagrees with the merges and oov buckets");
  if (lines.size() < static_cast<size_t>(5 + m + 3))
    throw fail(0, "too few lines for " + std::to_string(m) + " merges");
  const int64_t n_words = field(static_cast<size_t>(5 + m), "words");
  if (n_words > n_lines || lines.size() != static_cast<size_t>(5 + m + 1 + n_words + 2))
    throw fail(0,
               "wrong number of lines for " + std::to_string(m) + " merges and " + std::to_string(n_words) + " words");
  Tokenizer tok;
  tok.max_tokens_ = static_cast<int>(max_tokens);
  tok.oov_buckets_ = static_cast<int>(k_oov);
  std::map<std::pair<int32_t, int32_t>, int> dup;
  // bytes per id: a merge never makes a token longer than a word and its marker (each doubling
  // merge of a crafted file would double the memory otherwise).
  std::vector<size_t> length(kFirstMergeId, 1);
  length[kPadId] = 0;
  for (int64_t k = 0; k < m; ++k) {
    const int line = static_cast<int>(6 + k);
    long long a = -1, b = -1;
    char extra;
    if (std::sscanf(std::string(lines[5 + k]).c_str(), "%lld %lld %c", &a, &b, &extra) != 2)
      throw fail(line, "expected '<first id> <second id>'");
    const long long limit = kFirstMergeId + k;  // a merge may only use ids defined before it
    if (a < kFirstByteId || b < kFirstByteId || a >= limit || b >= limit)
      throw fail(line, "merge uses an id outside [1, " + std::to_string(limit) + ")");
    if (dup[{static_cast<int32_t>(a), static_cast<int32_t>(b)}]++) throw fail(line, "duplicate merge");
    const size_t n = length[static_cast<size_t>(a)] + length[static_cast<size_t>(b)];
    if (n > static_cast<size_t>(kMaxPieceBytes) + 1)
      throw fail(line, "merge makes a token of " + std::to_string(n) + " bytes, longer than any word");
    length.push_back(n);
    tok.merges_.emplace_back(static_cast<int32_t>(a), static_cast<int32_t>(b));
  }
  for (int64_t i = 0; i < n_words; ++i) {
    const std::string_view w = lines[6 + m + i];
    const bool ok =
        !w.empty() && w.size() <= static_cast<size_t>(kMaxPieceBytes) && std::none_of(w.begin(), w.end(), [](char c) {
          const auto u = static_cast<uint8_t>(c);
          return is_space(u) || is_punct(u) || (u >= 'A' && u <= 'Z');
        });
    if (!ok) throw fail(static_cast<int>(7 + m + i), "bad word '" + std::string(w) + "'");
    tok.words_.insert(std::string(w));
  }
  tok.rebuild_tables();
  const size_t seen_line = static_cast<size_t>(6 + m + n_words);
  const std::string_view seen = lines[seen_line];
  if (seen.substr(0, 5) != "seen " || static_cast<int64_t>(seen.size()) != 5 + vocab)
    throw fail(static_cast<int>(seen_line + 1), "expected 'seen' with one 0/1 per id");
  for (int64_t i = 0; i < vocab; ++i) {
    const char c = seen[5 + i];
    if (c != '0' && c != '1') throw fail(static_cast<int>(seen_line + 1), "bad character in 'seen'");
    tok.seen_[i] = c == '1';
  }
  return tok;
}

void Tokenizer::save(const std::string& path) const { write_file_atomic(path, serialize()); }

Tokenizer Tokenizer::load(const std::string& path) { return parse(read_file(path), path); }

}  // namespace mcil::lang
