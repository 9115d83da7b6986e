#include "lang/use/tokenizer.h"

#include <nlohmann/json.hpp>
#include <stdexcept>

#include "common/atomic_file.h"
#include "lang/use/nfkc.h"

namespace mcil::use {
namespace {

// the reference steps back by the piece's JavaScript string length (utf-16 units), not its
// code-point count; the two differ only for pieces outside the basic plane.
int utf16_length(std::u32string_view s) {
  int n = 0;
  for (char32_t c : s) n += c > 0xFFFF ? 2 : 1;
  return n;
}

}  // namespace

UseTokenizer UseTokenizer::from_file(const std::string& path) {
  std::string text;
  try {
    text = read_file(path);
  } catch (const std::exception& e) {
    throw std::runtime_error("sentence-encoder vocabulary " + path + ": cannot read (" + e.what() +
                             "); run deploy/fetch-encoder.sh");
  }
  return from_json(text, path);
}

UseTokenizer UseTokenizer::from_json(std::string_view json, const std::string& what) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(json);
  } catch (const std::exception& e) {
    throw std::runtime_error("sentence-encoder vocabulary " + what + ": not valid JSON (" + e.what() + ")");
  }
  if (!j.is_array() || j.size() <= size_t(kReservedCount))
    throw std::runtime_error("sentence-encoder vocabulary " + what + ": expected a JSON array of more than " +
                             std::to_string(kReservedCount) + " [piece, score] pairs");
  UseTokenizer t;
  t.nodes_.emplace_back();
  t.pieces_.reserve(j.size());
  t.back_len_.reserve(j.size());
  for (size_t i = 0; i < j.size(); ++i) {
    const auto& e = j[i];
    if (!e.is_array() || e.size() != 2 || !e[0].is_string() || !(e[1].is_number() || e[1].is_null()))
      throw std::runtime_error("sentence-encoder vocabulary " + what + ": entry " + std::to_string(i) +
                               " is not a [string, number|null] pair");
    const std::string piece = e[0].get<std::string>();
    const std::u32string cps = utf8_decode(piece);
    t.pieces_.push_back(piece);
    t.back_len_.push_back(utf16_length(cps));
    if (int(i) < kReservedCount || cps.empty()) continue;
    // null scores (a few pieces with ':') add as 0 in the reference's JavaScript arithmetic.
    const double score = e[1].is_null() ? 0.0 : e[1].get<double>();
    int node = 0;
    for (char32_t c : cps) {
      const uint64_t key = (uint64_t(node) << 21) | c;
      auto it = t.edges_.find(key);
      if (it == t.edges_.end()) {
        it = t.edges_.emplace(key, int(t.nodes_.size())).first;
        t.nodes_.emplace_back();
      }
      node = it->second;
    }
    // a duplicated piece keeps the later id and score, as the reference's trie does.
    t.nodes_[size_t(node)].id = int(i);
    t.nodes_[size_t(node)].score = score;
  }
  if (t.back_len_[kUnknownId] < 1)
    throw std::runtime_error("sentence-encoder vocabulary " + what + ": entry 0 (the unknown piece) is empty");
  return t;
}

int UseTokenizer::child(int node, char32_t c) const {
  auto it = edges_.find((uint64_t(node) << 21) | c);
  return it == edges_.end() ? -1 : it->second;
}

std::vector<int> UseTokenizer::encode(std::string_view text) const {
  // the reference: NFKC, then "▁" in front and every ' ' replaced by "▁".
  std::u32string s = nfkc(utf8_decode(text));
  if (s.empty()) return {};
  for (char32_t& c : s)
    if (c == U' ') c = kWordBoundary;
  s.insert(s.begin(), kWordBoundary);

  // viterbi over end positions. best[e] == 0 means "unset" in the reference, even when a path
  // really sums to 0; candidates for an end arrive by increasing start, and ties go to the later.
  const size_t n = s.size();
  std::vector<double> best(n + 1, 0.0);  // n+1
  std::vector<int> word(n + 1, kUnknownId);
  auto relax = [&](size_t start, size_t end, double score, int id) {
    const double v = score + best[start];
    if (best[end] == 0.0 || v >= best[end]) {
      best[end] = v;
      word[end] = id;
    }
  };
  for (size_t start = 0; start < n; ++start) {
    bool matched = false;
    int node = 0;
    for (size_t k = start; k < n; ++k) {
      node = child(node, s[k]);
      if (node < 0) break;
      const Node& nd = nodes_[size_t(node)];
      if (nd.id >= 0) {
        relax(start, k + 1, nd.score, nd.id);
        matched = true;
      }
    }
    if (!matched) relax(start, start + 1, 0.0, kUnknownId);  // an unknown symbol scores 0
  }

  // backtrack from the end, stepping by each chosen piece's length; merge runs of unknowns.
  std::vector<int> ids;
  for (long pos = long(n); pos > 0; pos -= back_len_[size_t(word[size_t(pos)])]) {
    const int id = word[size_t(pos)];
    if (id == kUnknownId && !ids.empty() && ids.back() == kUnknownId) continue;
    ids.push_back(id);
  }
  return {ids.rbegin(), ids.rend()};
}

}  // namespace mcil::use
