#include "lang/tokenizer.h"

#include <gtest/gtest.h>

#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <random>

#include "common/checksum.h"
#include "lang/grammar.h"
#include "lang/phrases.h"

namespace mcil::lang {
namespace {

const Tokenizer& tok() {
  static const Tokenizer t = Tokenizer::from_phrasebook(512);
  return t;
}

void expect_valid(const std::vector<int32_t>& ids, const Tokenizer& t) {
  EXPECT_LE(static_cast<int>(ids.size()), t.max_tokens());
  for (int32_t id : ids) {
    ASSERT_GE(id, 1);  // never pad
    ASSERT_LT(id, t.vocab_size());
  }
}

TEST(Tokenizer, LearnsTheRequestedVocabulary) {
  EXPECT_EQ(tok().vocab_size(), 512);
  EXPECT_EQ(tok().pad_id(), 0);
  EXPECT_EQ(tok().oov_buckets(), Tokenizer::kDefaultOovBuckets);
  EXPECT_EQ(tok().num_merges(), 512 - 257 - Tokenizer::kDefaultOovBuckets);
  // frequent words of the instructions become one token each.
  for (const char* w : {"drawer", "block", "the", "button"}) EXPECT_EQ(tok().encode(w).size(), 1u) << w;
}

TEST(Tokenizer, SmallCorpusStopsWhenNoPairRepeats) {
  const Tokenizer t = Tokenizer::train({"ab ab", "cd"}, 1000, 64, 0);
  // " a"+"b" style merges only for repeated pairs: " ab" twice, "cd" once.
  EXPECT_LT(t.vocab_size(), 1000);
  EXPECT_EQ(t.encode("ab").size(), 1u);
  EXPECT_EQ(t.encode("cd").size(), 3u);  // ' ', 'c', 'd': seen once, never merged
}

TEST(Tokenizer, RoundTripsNormalizedText) {
  EXPECT_EQ(tok().decode(tok().encode("Open the DRAWER, now!")), "open the drawer, now!");
  EXPECT_EQ(tok().decode(tok().encode("  slide   the door\tto the right ")), "slide the door to the right");
}

TEST(Tokenizer, CasingDoesNotChangeTokens) {
  EXPECT_EQ(tok().encode("PUSH the Red Button"), tok().encode("push the red button"));
}

TEST(Tokenizer, EmptyAndWhitespaceGiveNoTokens) {
  EXPECT_TRUE(tok().encode("").empty());
  EXPECT_TRUE(tok().encode(" \t\n\r ").empty());
}

TEST(Tokenizer, VeryLongInputIsTruncated) {
  const std::string one_word(100 * 1024, 'a');
  auto ids = tok().encode(one_word);  // one unknown word: one bucket id
  ASSERT_EQ(ids.size(), 1u);
  EXPECT_TRUE(tok().is_oov_bucket(ids[0]));
  const Tokenizer bytes = Tokenizer::train({"open the drawer"}, 300, 64, 0);  // byte fallback
  ids = bytes.encode(one_word);
  EXPECT_EQ(static_cast<int>(ids.size()), bytes.max_tokens());
  expect_valid(ids, bytes);
  std::string many;
  while (many.size() < 100 * 1024) many += "open the drawer then close it ";
  ids = tok().encode(many);
  EXPECT_EQ(static_cast<int>(ids.size()), tok().max_tokens());
  // truncation keeps the beginning.
  const auto head = tok().encode("open the drawer then close it");
  ASSERT_LT(head.size(), ids.size());
  EXPECT_TRUE(std::equal(head.begin(), head.end(), ids.begin()));
}

const std::vector<std::string>& odd_inputs() {
  static const std::vector<std::string> v = {
      "打开抽屉",         "🤖 open the drawer 👍", "ouvre le tiroir, s'il te plaît",
      "\xff\xfe\x80\xc3", std::string("a\0b", 3),      "закрой ящик",
      "open the drwer"};
  return v;
}

TEST(Tokenizer, OtherScriptsEmojiAndInvalidUtf8BecomeUnseenBuckets) {
  for (const std::string& s : odd_inputs()) {
    const auto ids = tok().encode(s);
    ASSERT_FALSE(ids.empty()) << s;
    expect_valid(ids, tok());
    int buckets = 0;
    for (int32_t id : ids) {
      if (!tok().is_oov_bucket(id)) continue;
      ++buckets;
      EXPECT_FALSE(tok().seen_in_training(id));
    }
    EXPECT_GE(buckets, 1) << s;
  }
  // known words around unknown ones keep their trained tokens.
  const auto a = tok().encode("open the drwer");
  const auto b = tok().encode("open the drawer");
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a[0], b[0]);
  EXPECT_TRUE(tok().is_oov_bucket(a.back()));
  EXPECT_FALSE(tok().is_oov_bucket(b.back()));
}

TEST(Tokenizer, ByteFallbackIsLosslessWithoutBuckets) {
  const Tokenizer t = Tokenizer::train(Phrasebook::get().train(sim::Task::kOpenDrawer), 400, 64, 0);
  for (const std::string& s : odd_inputs()) {
    const auto ids = t.encode(s);
    ASSERT_FALSE(ids.empty()) << s;
    expect_valid(ids, t);
    std::string want;
    for (char c : s) want += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    std::string got = t.decode(ids);
    std::erase(want, ' ');
    std::erase(got, ' ');
    EXPECT_EQ(got, want);
  }
  // bytes the training text never has are marked unseen.
  for (std::string s : {std::string("打"), std::string("🤖"), std::string("\xff")}) {
    bool any_unseen = false;
    for (int32_t id : t.encode(s)) any_unseen |= !t.seen_in_training(id);
    EXPECT_TRUE(any_unseen) << s;
  }
}

TEST(Tokenizer, SeenTableMarksExactlyTheTrainingIds) {
  EXPECT_FALSE(tok().seen_in_training(tok().pad_id()));
  EXPECT_FALSE(tok().seen_in_training(-1));
  EXPECT_FALSE(tok().seen_in_training(tok().vocab_size()));
  for (const auto& s : Phrasebook::get().train(sim::Task::kOpenDrawer))
    for (int32_t id : tok().encode(s)) ASSERT_TRUE(tok().seen_in_training(id)) << s;
  // every OOD-syn word is one unseen bucket id; every training word only seen ids.
  int checked = 0;
  for (auto& [key, syns] : Phrasebook::get().synonyms())
    for (auto& s : syns)
      for (auto& w : split_words(s)) {
        if (Phrasebook::get().train_words().count(w)) continue;
        const auto ids = tok().encode(w);
        ASSERT_EQ(ids.size(), 1u) << w;
        EXPECT_TRUE(tok().is_oov_bucket(ids[0])) << w;
        EXPECT_FALSE(tok().seen_in_training(ids[0])) << w;
        ++checked;
      }
  EXPECT_GT(checked, 50);
  for (const auto& w : Phrasebook::get().train_words()) {
    EXPECT_TRUE(tok().known_word(w)) << w;
    for (int32_t id : tok().encode(w)) EXPECT_TRUE(tok().seen_in_training(id)) << w;
  }
}

TEST(Tokenizer, TrainingIsDeterministic) {
  EXPECT_EQ(Tokenizer::from_phrasebook(512).serialize(), tok().serialize());
  EXPECT_NE(Tokenizer::from_phrasebook(400).serialize(), tok().serialize());
}

TEST(Tokenizer, BadArgumentsAreErrors) {
  EXPECT_THROW(Tokenizer::train({"a"}, 100), TokenizerError);
  EXPECT_THROW(Tokenizer::train({"a"}, 280), TokenizerError);  // < 257 + 32 buckets
  EXPECT_NO_THROW(Tokenizer::train({"a"}, 280, 64, 0));
  EXPECT_THROW(Tokenizer::train({"a"}, 300, 64, -1), TokenizerError);
  EXPECT_THROW(Tokenizer::train({"a"}, 300, 0), TokenizerError);
  EXPECT_THROW(tok().token_bytes(tok().vocab_size()), TokenizerError);
  EXPECT_THROW(tok().token_bytes(-3), TokenizerError);
  EXPECT_EQ(tok().token_bytes(0), "");
}

TEST(Tokenizer, EncodeIntoReusesTheBuffer) {
  std::vector<int32_t> out;
  tok().encode_into("open the drawer all the way and then push the red button", &out);
  const auto* data = out.data();
  const size_t cap = out.capacity();
  for (int i = 0; i < 100; ++i) tok().encode_into("close the drawer", &out);
  EXPECT_EQ(out.data(), data);
  EXPECT_EQ(out.capacity(), cap);
  EXPECT_EQ(out, tok().encode("close the drawer"));
}

TEST(Tokenizer, EncodePaddedFillsABatchRow) {
  int32_t row[12];
  std::fill(row, row + 12, -7);
  const auto ids = tok().encode("push the red button");
  const int n = tok().encode_padded("push the red button", row, 10);
  ASSERT_EQ(n, static_cast<int>(ids.size()));
  EXPECT_TRUE(std::equal(ids.begin(), ids.end(), row));
  for (int i = n; i < 10; ++i) EXPECT_EQ(row[i], tok().pad_id());
  EXPECT_EQ(row[10], -7);  // nothing written past L
  EXPECT_EQ(tok().encode_padded("open the drawer then close the drawer then open it", row, 3), 3);
  EXPECT_EQ(tok().encode_padded("", row, 4), 0);
  EXPECT_EQ(row[0], tok().pad_id());
}

TEST(Tokenizer, FileRoundTrip) {
  const std::string dir = std::string(MCIL_BINARY_DIR) + "/tmp_tokenizer_test";
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/vocab.txt";
  tok().save(path);
  const Tokenizer back = Tokenizer::load(path);
  EXPECT_EQ(back.serialize(), tok().serialize());
  EXPECT_EQ(back.fingerprint(), tok().fingerprint());
  EXPECT_EQ(back.max_tokens(), tok().max_tokens());
  for (int32_t id = 0; id < tok().vocab_size(); ++id) ASSERT_EQ(back.seen_in_training(id), tok().seen_in_training(id));
  EXPECT_EQ(back.oov_buckets(), tok().oov_buckets());
  EXPECT_EQ(back.encode("shove the crimson brick"), tok().encode("shove the crimson brick"));
  for (const auto& s : Phrasebook::get().test(sim::Task::kSweepLeft)) EXPECT_EQ(back.encode(s), tok().encode(s));
  EXPECT_THROW(Tokenizer::load(dir + "/missing.txt"), std::runtime_error);
  std::filesystem::remove_all(dir);
}

// the text with its crc32 line recomputed: damage that the checksum alone would not catch.
std::string reseal(std::string text) {
  const size_t p = text.rfind("crc32 ");
  text.resize(p);
  char crc[32];
  std::snprintf(crc, sizeof crc, "crc32 %08" PRIx32 "\n", crc32(text));
  return text + crc;
}

void expect_refused(const std::string& text, const std::string& what) {
  try {
    Tokenizer::parse(text, "test.vocab");
    FAIL() << "accepted a vocabulary that should say: " << what;
  } catch (const TokenizerError& e) {
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("test.vocab"), std::string::npos) << e.what();
  }
}

TEST(Tokenizer, DamagedFilesAreRefusedWithAReason) {
  const std::string good = tok().serialize();
  EXPECT_NO_THROW(Tokenizer::parse(good, "test.vocab"));
  std::string flipped = good;
  flipped[good.find("merges") + 12] ^= 0x01;
  expect_refused(flipped, "checksum mismatch");
  expect_refused(good.substr(0, good.size() / 2), "truncated");
  expect_refused(good.substr(0, good.size() - 1), "truncated");
  expect_refused("hello\n", "not a tokenizer vocabulary");
  expect_refused("", "not a tokenizer vocabulary");
  std::string v2 = good;
  v2.replace(0, 16, "mcil-tokenizer 2");
  expect_refused(reseal(v2), "unsupported format");
  // a merge that points at an id not yet defined, with a valid checksum.
  std::string bad = good;
  const size_t m = bad.find('\n', bad.find("merges")) + 1;
  bad.replace(m, bad.find(' ', m) - m, "9999");
  expect_refused(reseal(bad), "outside");
  std::string size = good;
  size.replace(size.find("vocab_size 512"), 14, "vocab_size 513");
  expect_refused(reseal(size), "disagrees");
  std::string word = good;
  word.replace(word.find("\nblock\n"), 7, "\nBl ck\n");
  expect_refused(reseal(word), "bad word");
}

// `good` with the number of its "<key> N" line replaced by `value`, resealed.
std::string with_count(const std::string& good, const std::string& key, const std::string& value) {
  std::string t = good;
  const size_t at = t.find("\n" + key + " ") + key.size() + 2;
  t.replace(at, t.find('\n', at) - at, value);
  return reseal(t);
}

int64_t count_of(const std::string& text, const std::string& key) {
  const size_t at = text.find("\n" + key + " ") + key.size() + 2;
  return std::stoll(text.substr(at, text.find('\n', at) - at));
}

// a vocabulary of `n` merges, each of the previous one with itself: token k has 2^(k+1) bytes.
std::string doubling_merges(int n) {
  std::string t = "mcil-tokenizer 1 byte-bpe\nvocab_size " + std::to_string(257 + n) +
                  "\nmax_tokens 64\noov_buckets 0\nmerges " + std::to_string(n) + "\n";
  for (int k = 0; k < n; ++k) t += k == 0 ? "98 98\n" : std::to_string(256 + k) + " " + std::to_string(256 + k) + "\n";
  t += "words 0\nseen " + std::string(257 + n, '0') + "\n";
  return reseal(t + "crc32 00000000\n");
}

// a crafted file's merges would build tokens of 2^26 bytes: refused at the first that is longer
// than a word (and its start marker) can be.
TEST(Tokenizer, MergesLongerThanAWordAreRefused) {
  EXPECT_NO_THROW(Tokenizer::parse(doubling_merges(5), "test.vocab"));  // 32 bytes: a word
  expect_refused(doubling_merges(26), "longer than any word");
}

// counts the file cannot hold are refused before anything is sized by them.
TEST(Tokenizer, CountsBeyondTheFileAreRefused) {
  const std::string good = tok().serialize();
  const int64_t merges = count_of(good, "merges");
  const std::string two31 = std::to_string(int64_t(1) << 31);
  expect_refused(with_count(with_count(good, "oov_buckets", two31), "vocab_size",
                            std::to_string(Tokenizer::kFirstMergeId + merges + (int64_t(1) << 31))),
                 "larger than the file");
  expect_refused(with_count(good, "max_tokens", two31), "max_tokens");
  expect_refused(with_count(good, "words", std::to_string(INT64_MAX)), "wrong number of lines");
  expect_refused(with_count(good, "merges", std::to_string(INT64_MAX - 3)), "larger than the file");
}

// what a vocabulary that parsed allows whatever was done to its file: tokens no longer than a
// word, and encodings inside the vocabulary.
void expect_usable(const Tokenizer& t) {
  for (int32_t id = 0; id < t.vocab_size(); ++id)
    ASSERT_LE(t.token_bytes(id).size(), size_t(Tokenizer::kMaxPieceBytes) + 1) << id;
  const std::string long_word(40, 'z');
  for (const std::string s : {"open the drawer", "Push the RED block, then grab it!", "\xff\xfe \u2713"})
    expect_valid(t.encode(s + " " + long_word), t);
}

// parses `text`: true if it parsed (and is usable), false if refused with a TokenizerError
// naming the file. Anything else fails the test.
bool parses(const std::string& text) {
  try {
    expect_usable(Tokenizer::parse(text, "fuzz.vocab"));
    return true;
  } catch (const TokenizerError& e) {
    EXPECT_NE(std::string(e.what()).find("fuzz.vocab"), std::string::npos) << e.what();
    return false;
  }
}

TEST(Tokenizer, FuzzedFilesAreRefusedOrUsable) {
  const std::string good = tok().serialize();
  ASSERT_TRUE(parses(good));
  const int64_t merges = count_of(good, "merges"), oov = count_of(good, "oov_buckets");
  int parsed = 0, cases = 0;
  auto check = [&](const std::string& text) {
    parsed += parses(text);
    ++cases;
  };
  // each count set to crafted values, resealed; oov_buckets and merges also with a vocab_size
  // that agrees. (Counts in 2^24..2^31-1 are left out: a reader without the bounds would build
  // that many strings before failing; 2^31 and up make the point without gigabytes.)
  std::vector<uint64_t> values = {0, 1, 2, 31, 32, 33, 64, 255, 256, 257, 4096, 4097, 1u << 24, 1u << 31};
  for (int bits : {32, 62, 63})
    for (uint64_t x : {(uint64_t(1) << bits) - 1, uint64_t(1) << bits, (uint64_t(1) << bits) + 1}) values.push_back(x);
  values.push_back(UINT64_MAX);
  for (uint64_t v : values) {
    const std::string n = std::to_string(v);
    for (const char* key : {"vocab_size", "max_tokens", "oov_buckets", "merges", "words"})
      check(with_count(good, key, n));
    check(with_count(with_count(good, "oov_buckets", n), "vocab_size",
                     std::to_string(uint64_t(Tokenizer::kFirstMergeId + merges) + v)));
    check(with_count(with_count(good, "merges", n), "vocab_size",
                     std::to_string(uint64_t(Tokenizer::kFirstMergeId + oov) + v)));
  }
  // random truncations and bit flips, as they come and resealed (so the checks behind the
  // checksum see them)
  std::mt19937_64 rng(17);
  for (int k = 0; k < 3000; ++k) {
    std::string t = good;
    if (rng() % 3 == 0) {
      t.resize(rng() % good.size());
    } else {
      for (int f = 1 + int(rng() % 4); f > 0; --f) t[rng() % t.size()] ^= char(1 << (rng() % 8));
    }
    check(t);
    if (t.rfind("crc32 ") != std::string::npos) check(reseal(t));
  }
  EXPECT_GT(parsed, 1);
  EXPECT_LT(parsed, cases);
}

}  // namespace
}  // namespace mcil::lang
