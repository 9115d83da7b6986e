// the Universal Sentence Encoder lite tokenizer: SentencePiece unigram pieces with scores
// (vocab.json), segmented by Viterbi exactly as the reference TensorFlow.js tokenizer does,
// including its quirks (see README.md: unknown symbols score 0, null scores count as 0, ties go to
// the shorter piece, runs of unknowns merge into one id 0).
#pragma once
#include <cstdint>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace mcil::use {

class UseTokenizer {
 public:
  static constexpr int kUnknownId = 0;
  static constexpr int kReservedCount = 6;           // ids 0..5 (unk, <s>, </s>, 3 extras) are never matched
  static constexpr char32_t kWordBoundary = 0x2581;  // "▁"

  // vocab.json: a JSON array of [piece, score] pairs (score may be null). throws naming `path`.
  static UseTokenizer from_file(const std::string& path);
  // the same from JSON text; `what` names the source in errors.
  static UseTokenizer from_json(std::string_view json, const std::string& what);

  // text (utf-8) -> piece ids. empty text gives no ids.
  std::vector<int> encode(std::string_view text) const;

  int vocab_size() const { return int(pieces_.size()); }
  const std::string& piece(int id) const { return pieces_.at(size_t(id)); }

 private:
  struct Node {
    int id = -1;  // piece ending here, -1 if none
    double score = 0;
  };
  int child(int node, char32_t c) const;

  std::vector<std::string> pieces_;          // utf-8, by id
  std::vector<int> back_len_;                // by id: how far the reference's backtracking steps (utf-16 length)
  std::vector<Node> nodes_;                  // trie; node 0 is the root
  std::unordered_map<uint64_t, int> edges_;  // (node << 21 | code point) -> child node
};

}  // namespace mcil::use
