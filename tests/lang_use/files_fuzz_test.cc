// the sentence encoder's file readers on fuzzed files (no download needed): the TF.js weights
// manifest with crafted shapes and wrong JSON types, the vocabulary with crafted entries, and
// both truncated and bit-flipped. Every case either reads with consistent contents or throws
// std::runtime_error naming the file; none crashes or allocates beyond the bytes there are.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "common/atomic_file.h"
#include "lang/use/tfjs_weights.h"
#include "lang/use/tokenizer.h"
#include "tests/common/fuzz.h"
#include "tests/lang_use/test_util.h"

namespace mcil::use {
namespace {

using mcil::testing::crafted_values;
using mcil::testing::damaged;
using mcil::testing::write_raw;

constexpr int kRandomCases = 2000;

// model.json of a [2,3] float32 "w" and a scalar int32 "n" over two shards (28 bytes), with the
// shape of "w" and the manifest's other JSON values as given.
std::string manifest(const std::string& w_shape = "[2, 3]", const std::string& name = "\"w\"",
                     const std::string& dtype = "\"float32\"", const std::string& paths = "[\"s1\", \"s2\"]") {
  return "{\"modelTopology\": {}, \"weightsManifest\": [{\"paths\": " + paths + ", \"weights\": [{\"name\": " + name +
         ", \"shape\": " + w_shape + ", \"dtype\": " + dtype +
         "}, {\"name\": \"n\", \"shape\": [], \"dtype\": \"int32\"}]}]}";
}

std::string shard_bytes() {
  const float w[6] = {1, 2, 3, 4, 5, 6};
  const int32_t n = 128;
  return std::string(reinterpret_cast<const char*>(w), sizeof w) + std::string(reinterpret_cast<const char*>(&n), 4);
}

void write_model(const std::string& dir, const std::string& model, const std::string& shards) {
  write_raw(dir + "/model.json", model);
  write_raw(dir + "/s1", shards.substr(0, std::min<size_t>(16, shards.size())));
  write_raw(dir + "/s2", shards.size() > 16 ? shards.substr(16) : "");
}

// reads the model in `dir`: true if it read (then every tensor holds as many values as its shape
// says), false if refused with a std::runtime_error naming a file in `dir`. Anything else fails.
bool weights_read(const std::string& dir) {
  try {
    const TfjsWeights w = read_tfjs_weights(dir);
    for (const auto& [name, t] : w.tensors) {
      unsigned __int128 n = 1;
      for (int64_t d : t.shape) n *= static_cast<unsigned __int128>(d);
      EXPECT_TRUE(n == t.f32.size() + t.i32.size()) << name;
    }
    return true;
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(dir + "/"), std::string::npos) << e.what();
    return false;
  }
}

TEST(TfjsWeightsFuzz, CraftedShapesAndTypes) {
  testing::TempDir d;
  const std::string good = shard_bytes();
  write_model(d.path, manifest(), good);
  ASSERT_TRUE(weights_read(d.path));
  int loaded = 0, cases = 0;
  auto check = [&](const std::string& model) {
    write_model(d.path, model, good);
    loaded += weights_read(d.path);
    ++cases;
  };
  // dimensions whose products wrap around 2^64 to what the shards hold, and the like
  for (uint64_t v : crafted_values(good.size())) {
    const std::string x = std::to_string(v);
    for (const std::string& shape : {"[" + x + "]", "[" + x + ", 6]", "[2, " + x + "]", "[" + x + ", " + x + "]",
                                     "[" + x + ", 4, 2]", "[3, 2, " + x + "]"})
      check(manifest(shape));
  }
  // JSON values of the wrong type where strings, arrays and numbers belong
  for (const std::string bad : {"5", "null", "[]", "{}", "\"x\"", "true", "-1", "1.5"}) {
    check(manifest(bad));
    check(manifest("[2, 3]", bad));
    check(manifest("[2, 3]", "\"w\"", bad));
    check(manifest("[2, 3]", "\"w\"", "\"float32\"", bad));
    check(manifest("[" + bad + ", 3]"));
  }
  EXPECT_GT(loaded, 1);  // [1, 6] and [3, 2, 1] among others
  EXPECT_LT(loaded, cases);
}

// the scalar "n" comes last: with 0-3 of its 4 bytes left the file is too short. (An element count
// not compared with the bytes left for a scalar once read past the end and wrapped the offset.)
TEST(TfjsWeightsFuzz, TrailingScalarWithoutItsBytesIsTooShort) {
  testing::TempDir d;
  const std::string good = shard_bytes();
  for (size_t cut = 24; cut < 28; ++cut) {
    write_model(d.path, manifest(), good.substr(0, cut));
    try {
      read_tfjs_weights(d.path);
      ADD_FAILURE() << "read with " << cut << " of 28 bytes";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("short"), std::string::npos) << cut << ": " << e.what();
    }
  }
}

TEST(TfjsWeightsFuzz, RandomTruncationsAndBitFlips) {
  testing::TempDir d;
  const std::string model = manifest(), shards = shard_bytes();
  std::mt19937_64 rng(17);
  int loaded = 0;
  for (int k = 0; k < kRandomCases; ++k) {
    // the manifest, or the shards' bytes (cut at 16 into the two files as before)
    if (k % 2)
      write_model(d.path, damaged(model, rng), shards);
    else
      write_model(d.path, model, damaged(shards, rng));
    loaded += weights_read(d.path);
  }
  EXPECT_GT(loaded, 0);  // flipped float bits are just other values
  EXPECT_LT(loaded, kRandomCases);
}

// parses a vocabulary: true if it parsed (then encoding gives ids inside it), false if refused
// with a std::runtime_error naming it. Anything else fails the test.
bool vocab_parses(const std::string& json) {
  try {
    const UseTokenizer t = UseTokenizer::from_json(json, "fuzz-vocab.json");
    for (const char* s : {"open the drawer", "caf\xc3\xa9 fi \xf0\x9f\x98\x80", "\xff zz"})
      for (int id : t.encode(s)) {
        EXPECT_GE(id, 0);
        EXPECT_LT(id, t.vocab_size());
      }
    return true;
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("fuzz-vocab.json"), std::string::npos) << e.what();
    return false;
  }
}

TEST(UseVocabFuzz, CraftedEntriesTruncationsAndBitFlips) {
  const std::string good = read_file(testing::source_path("tests/lang_use/tiny_vocab.json"));
  ASSERT_TRUE(vocab_parses(good));
  const size_t end = good.rfind(']');  // of the whole array
  int parsed = 0, cases = 0;
  auto check = [&](const std::string& json) {
    parsed += vocab_parses(json);
    ++cases;
  };
  // one more entry of each odd kind, and replacements of the first entry (the unknown piece)
  for (const std::string e : {"[5, 1]", "[\"a\"]", "[\"a\", \"x\"]", "{}", "[]", "[\"a\", 1e999]", "[\"a\", -1e308]",
                              "[\"\", 0]", "[\"\\ud800\", 0]", "[\"a\", 1, 2]", "null"}) {
    check(good.substr(0, end) + ", " + e + "]");
    check("[" + e + good.substr(good.find(',', good.find(']'))));
  }
  check("[]");
  check("{}");
  check("[[\"a\", 0]]");
  std::mt19937_64 rng(17);
  for (int k = 0; k < kRandomCases; ++k) check(damaged(good, rng));
  EXPECT_GT(parsed, 1);
  EXPECT_LT(parsed, cases);
}

}  // namespace
}  // namespace mcil::use
