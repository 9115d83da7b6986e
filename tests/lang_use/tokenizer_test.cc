// tokenizer and NFKC: against the reference tokenizer's output on a tiny committed vocab (no
// download needed), on odd input, and (when the model is fetched) on the real vocab's golden ids.
#include "lang/use/tokenizer.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>

#include "common/atomic_file.h"
#include "lang/use/nfkc.h"
#include "tests/lang_use/test_util.h"

namespace mcil::use {
namespace {
using testing::source_path;

std::string nfkc8(const std::string& s) { return utf8_encode(nfkc(utf8_decode(s))); }

UseTokenizer tiny() { return UseTokenizer::from_file(source_path("tests/lang_use/tiny_vocab.json")); }

TEST(Nfkc, CompatibilityForms) {
  EXPECT_EQ(nfkc8("ﬁ"), "fi");           // ligature
  EXPECT_EQ(nfkc8("ＡＢｃ１"), "ABc1");  // fullwidth
  EXPECT_EQ(nfkc8("x²"), "x2");          // superscript
  EXPECT_EQ(nfkc8("①"), "1");
  EXPECT_EQ(nfkc8("½"),
            "1\xE2\x81\x84"
            "2");               // 1 U+2044 2
  EXPECT_EQ(nfkc8("ｶ"), "カ");  // halfwidth katakana
  EXPECT_EQ(nfkc8("a\xC2\xA0"
                  "b"),
            "a b");  // no-break space
  EXPECT_EQ(nfkc8("open the drawer"), "open the drawer");
  EXPECT_EQ(nfkc8(""), "");
}

TEST(Nfkc, CanonicalCompositionAndOrdering) {
  EXPECT_EQ(nfkc8("e\xCC\x81"), "é");  // e + U+0301
  EXPECT_EQ(nfkc8("é"), "é");          // stays composed
  // U+0307 (class 230) before U+0323 (class 220) reorders, then both compose onto s: ṩ (U+1E69).
  EXPECT_EQ(nfkc8("s\xCC\x87\xCC\xA3"), "\xE1\xB9\xA9");
  EXPECT_EQ(nfkc8("\xE1\x84\x92\xE1\x85\xA1\xE1\x86\xAB"), "한");  // conjoining jamo compose to a syllable
  EXPECT_EQ(nfkc8("한"), "한");
  EXPECT_EQ(nfkc8("\xCC\x81"
                  "a"),
            "\xCC\x81"
            "a");              // a leading mark has nothing to join
  EXPECT_EQ(nfkc8("Å"), "Å");  // U+212B ANGSTROM SIGN -> U+00C5
}

TEST(Nfkc, Utf8DecodingReplacesInvalidBytes) {
  EXPECT_EQ(utf8_decode("a\xFF"
                        "b"),
            (std::u32string{U'a', 0xFFFD, U'b'}));
  EXPECT_EQ(utf8_decode("\xE2\x82"), (std::u32string{0xFFFD}));  // truncated 3-byte sequence
  EXPECT_EQ(utf8_decode("\xC0\xAF"), (std::u32string{0xFFFD}));  // overlong '/'
  EXPECT_EQ(utf8_decode("😀"), (std::u32string{0x1F600}));
  EXPECT_EQ(utf8_encode(utf8_decode("héllo 😀 打开")), "héllo 😀 打开");
}

// every case the reference tokenizer (@energetic-ai/embeddings) produced on the tiny vocab.
TEST(UseTokenizer, MatchesReferenceOnTinyVocab) {
  const auto j = nlohmann::json::parse(read_file(source_path("tests/lang_use/tiny_vocab_expected.json")));
  const UseTokenizer t = tiny();
  int n = 0;
  for (const auto& c : j.at("cases")) {
    const std::string text = c.at("text").get<std::string>();
    EXPECT_EQ(t.encode(text), c.at("ids").get<std::vector<int>>()) << "text: \"" << text << "\"";
    ++n;
  }
  EXPECT_GE(n, 20);
}

TEST(UseTokenizer, OddInput) {
  const UseTokenizer t = tiny();
  EXPECT_TRUE(t.encode("").empty());
  // emoji and other scripts are unknown; a run of unknowns is one id 0, after the word marker.
  EXPECT_EQ(t.encode("😀😀😀"), (std::vector<int>{6, 0}));
  EXPECT_EQ(t.encode("打开抽屉"), (std::vector<int>{6, 0}));
  EXPECT_EQ(t.encode("\xFF\xFE"), (std::vector<int>{6, 0}));  // invalid utf-8 -> U+FFFD -> unknown
  // duplicated piece "2" (ids 39 and 46): the later one wins, as in the reference's trie.
  EXPECT_EQ(t.encode("2"), (std::vector<int>{6, 46}));
  // very long input: linear-time segmentation, every id valid.
  std::string longtext;
  for (int i = 0; i < 20000; ++i) longtext += "open the drawer ";
  const auto ids = t.encode(longtext);
  EXPECT_EQ(ids.size(), 3u * 20000 + 1);  // 3 pieces per phrase + the trailing "▁"
  for (int id : ids) ASSERT_TRUE(id >= 0 && id < t.vocab_size());
}

TEST(UseTokenizer, BadVocabularyNamesTheFile) {
  testing::TempDir d;
  const std::string p = d.path + "/vocab.json";
  try {
    UseTokenizer::from_file(p);
    FAIL() << "missing file accepted";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
  }
  for (const std::string bad :
       {"[[\"a\",1]", "{\"a\":1}", "[[\"a\"],[\"b\",1],[\"c\",1],[\"d\",1],[\"e\",1],[\"f\",1],[\"g\",1]]",
        "[[\"\xEF\xBF\xBD\",0],[\"<s>\",0],[\"</s>\",0],[\"x\",0],[\"y\",0],[\"z\",0],[\"a\",\"high\"]]"}) {
    write_file_atomic(p, bad);
    try {
      UseTokenizer::from_file(p);
      FAIL() << "accepted " << bad;
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    }
  }
}

// the real vocab: our ids equal the reference's for all golden sentences.
TEST(UseTokenizer, MatchesReferenceOnRealVocab) {
  const std::string dir = testing::model_dir_or_empty();
  if (dir.empty()) GTEST_SKIP() << testing::kNoModel;
  const UseTokenizer t = UseTokenizer::from_file(dir + "/vocab.json");
  const auto golden = testing::load_golden(source_path("tests/lang_use/golden.json"));
  ASSERT_GE(golden.size(), 200u);
  for (const auto& g : golden) EXPECT_EQ(t.encode(g.text), g.ids) << "text: \"" << g.text << "\"";
}

// 400 seeded random strings over a tricky alphabet (null-score ':' pieces, combining marks, NFKC
// forms, unknown scripts, emoji), segmented by the reference on the real vocab.
TEST(UseTokenizer, MatchesReferenceOnFuzzStrings) {
  const std::string dir = testing::model_dir_or_empty();
  if (dir.empty()) GTEST_SKIP() << testing::kNoModel;
  const UseTokenizer t = UseTokenizer::from_file(dir + "/vocab.json");
  const auto j = nlohmann::json::parse(read_file(source_path("tests/lang_use/golden_tokens.json")));
  int n = 0;
  for (const auto& c : j.at("cases")) {
    const std::string text = c.at("text").get<std::string>();
    EXPECT_EQ(t.encode(text), c.at("ids").get<std::vector<int>>()) << "text: \"" << text << "\"";
    ++n;
  }
  EXPECT_EQ(n, 400);
}

}  // namespace
}  // namespace mcil::use
