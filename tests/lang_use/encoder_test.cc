// the Universal Sentence Encoder lite in C++ against the reference TensorFlow.js embeddings
// (tests/lang_use/golden.json, made by lang/use/golden/make_golden.js), plus errors on damaged
// model files and the embedding cache. needs deploy/fetch-encoder.sh; SKIPs without it.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include "common/atomic_file.h"
#include "lang/use/sentence_encoder.h"
#include "lang/use/use_lite.h"
#include "tests/lang_use/test_util.h"

namespace mcil::use {
namespace {
namespace fs = std::filesystem;
using testing::TempDir;

// one encoder for the whole binary: loading reads 28 MB.
UseLiteEncoder* shared_encoder() {
  static std::unique_ptr<UseLiteEncoder> enc = [] {
    const std::string dir = testing::model_dir_or_empty();
    return dir.empty() ? nullptr : std::make_unique<UseLiteEncoder>(dir);
  }();
  return enc.get();
}

#define NEED_MODEL()                      \
  UseLiteEncoder* enc = shared_encoder(); \
  if (!enc) GTEST_SKIP() << testing::kNoModel

TEST(UseLite, MatchesReferenceEmbeddings) {
  NEED_MODEL();
  const auto golden = testing::load_golden(testing::source_path("tests/lang_use/golden.json"));
  ASSERT_GE(golden.size(), 200u);
  std::vector<float> v(512);
  float worst = 1;
  std::string worst_text;
  for (const auto& g : golden) {
    enc->encode(g.text, v.data());
    const float c = cosine(v.data(), g.vec.data(), 512);
    // README's claim. The reference vectors are int8, which alone costs up to 1 - 0.9999921
    // (golden.json's quant_min_cos): the bound leaves 2e-6 for our arithmetic (it used to be 0.999).
    EXPECT_GE(c, 0.99999f) << "text: \"" << g.text << "\"";
    if (c < worst) worst = c, worst_text = g.text;
  }
  std::printf("min cosine to reference over %zu sentences: %.6f (\"%.60s\")\n", golden.size(), worst,
              worst_text.c_str());
}

TEST(UseLite, OutputIsUnitLengthAndDeterministic) {
  NEED_MODEL();
  std::vector<float> a(512), b(512);
  for (const std::string& t : std::vector<std::string>{"", "open the drawer", "😀", std::string(5000, 'a')}) {
    enc->encode(t, a.data());
    enc->encode(t, b.data());
    double n = 0;
    for (float x : a) n += double(x) * x;
    EXPECT_NEAR(std::sqrt(n), 1.0, 1e-5) << t.substr(0, 20);
    EXPECT_EQ(a, b) << t.substr(0, 20);
    for (float x : a) ASSERT_TRUE(std::isfinite(x));
  }
}

// encode is thread-safe and threads do not wait for each other (each call takes its own scratch):
// sentences encoded by four threads at once are bit for bit those of one thread. (`mcil run`
// embeds a TransferLangLfP run's instructions in an OpenMP loop over it: replay/batch_builder.cc
// embed_rows; it used to run one sentence at a time behind a lock.)
TEST(UseLite, ThreadsEncodeSideBySideBitForBit) {
  NEED_MODEL();
  const auto golden = testing::load_golden(testing::source_path("tests/lang_use/golden.json"));
  const size_t n = std::min<size_t>(golden.size(), 64);
  std::vector<float> one(n * 512), many(n * 512);
  for (size_t i = 0; i < n; ++i) enc->encode(golden[i].text, &one[i * 512]);
  std::vector<std::thread> threads;
  for (size_t k = 0; k < 4; ++k)
    threads.emplace_back([&, k] {
      for (size_t i = k; i < n; i += 4) enc->encode(golden[i].text, &many[i * 512]);
    });
  for (auto& t : threads) t.join();
  for (size_t i = 0; i < n; ++i)
    EXPECT_EQ(0, std::memcmp(&one[i * 512], &many[i * 512], 512 * sizeof(float))) << "\"" << golden[i].text << "\"";
}

// the graph keeps the first 128 tokens: a longer text embeds as its first 128 tokens.
TEST(UseLite, ClipsToMaxTokens) {
  NEED_MODEL();
  std::string text;
  for (int i = 0; i < 100; ++i) text += "open the drawer and ";
  auto ids = enc->tokenizer().encode(text);
  ASSERT_GT(ids.size(), size_t(enc->max_tokens()));
  std::vector<float> a(512), b(512), c(512);
  enc->encode_ids(ids, a.data());
  ids.resize(size_t(enc->max_tokens()));
  enc->encode_ids(ids, b.data());
  EXPECT_EQ(a, b);
  ids.resize(size_t(enc->max_tokens()) - 1);
  enc->encode_ids(ids, c.data());
  EXPECT_NE(a, c);
  EXPECT_THROW(enc->encode_ids({1, 99999}, a.data()), std::invalid_argument);
}

TEST(UseLite, ParaphrasesScoreHigherThanUnrelated) {
  NEED_MODEL();
  auto emb = [&](const std::string& t) {
    std::vector<float> v(512);
    enc->encode(t, v.data());
    return v;
  };
  struct Case {
    std::string a, similar, unrelated;
  };
  const Case cases[] = {
      {"open the drawer", "pull the drawer open", "the stock market fell sharply"},
      {"press the red button", "push the red button", "my cat sleeps on the sofa"},
      {"rotate the block to the left", "turn the block left", "what is the capital of France?"},
      {"close the sliding door", "slide the door shut", "she plays the violin beautifully"},
      {"pick up the block", "grab the block", "please send me the report by Friday"},
  };
  for (const auto& c : cases) {
    const auto a = emb(c.a), s = emb(c.similar), u = emb(c.unrelated);
    const float cs = cosine(a.data(), s.data(), 512), cu = cosine(a.data(), u.data(), 512);
    EXPECT_GT(cs, cu + 0.2f) << c.a << " ~ " << c.similar << " (" << cs << ") vs " << c.unrelated << " (" << cu << ")";
  }
}

// a copy of the model directory (links for the big shards), to damage one file at a time.
std::string copy_model(const std::string& to) {
  const std::string from = testing::model_dir_or_empty();
  fs::create_directories(to);
  for (const auto& e : fs::directory_iterator(from)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("group1-shard", 0) == 0)
      fs::create_symlink(e.path(), to + "/" + name);
    else
      fs::copy_file(e.path(), to + "/" + name);
  }
  return to;
}

void expect_error_naming(const std::string& dir, const std::string& file, const std::string& words) {
  try {
    UseLiteEncoder e(dir);
    FAIL() << "damaged " << file << " accepted";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(dir + "/" + file), std::string::npos) << m;
    EXPECT_NE(m.find(words), std::string::npos) << m;
  }
}

TEST(UseLite, DamagedOrMissingFilesAreNamed) {
  NEED_MODEL();
  TempDir t;
  const std::string shard = "group1-shard3of7";
  {
    const std::string d = copy_model(t.path + "/missing");
    fs::remove(d + "/" + shard);
    expect_error_naming(d, shard, "cannot read");
  }
  {
    const std::string d = copy_model(t.path + "/short");
    std::string b = read_file(d + "/group1-shard7of7");
    fs::remove(d + "/group1-shard7of7");
    write_file_atomic(d + "/group1-shard7of7", b.substr(0, b.size() - 100));
    expect_error_naming(d, "group1-shard7of7", "too short");
  }
  {
    const std::string d = copy_model(t.path + "/flipped");
    std::string b = read_file(d + "/" + shard);
    b[12345] ^= 0x40;
    fs::remove(d + "/" + shard);
    write_file_atomic(d + "/" + shard, b);
    expect_error_naming(d, shard, "damaged");
  }
  {
    const std::string d = copy_model(t.path + "/badjson");
    std::string b = read_file(d + "/model.json");
    write_file_atomic(d + "/model.json", b.substr(0, b.size() / 2));
    expect_error_naming(d, "model.json", "not valid JSON");
  }
  {
    const std::string d = copy_model(t.path + "/novocab");
    fs::remove(d + "/vocab.json");
    expect_error_naming(d, "vocab.json", "cannot read");
  }
  EXPECT_THROW(open_sentence_encoder(t.path + "/nonexistent"), std::runtime_error);
}

// a counting stand-in encoder, so the cache is tested without the model.
struct CountingEncoder : SentenceEncoder {
  int calls = 0;
  std::string id_ = "counting:v1";
  int dim() const override { return 4; }
  std::string name() const override { return "counting"; }
  std::string id() const override { return id_; }
  void encode(std::string_view text, float* out) override {
    ++calls;
    for (int i = 0; i < 4; ++i) out[i] = float(text.size()) + 0.25f * float(i);
  }
};

TEST(EmbeddingCache, EmbedsEachTextOnceAndPersists) {
  TempDir t;
  const std::string file = t.path + "/cache/emb.bin";
  float v[4];
  {
    auto inner = std::make_unique<CountingEncoder>();
    auto* raw = inner.get();
    CachedSentenceEncoder c(std::move(inner), file);
    c.encode("open the drawer", v);
    c.encode("open the drawer", v);
    c.encode("close it", v);
    EXPECT_EQ(raw->calls, 2);
    EXPECT_EQ(c.hits(), 1);
    EXPECT_EQ(c.size(), 2u);
  }  // saved on destruction
  {
    auto inner = std::make_unique<CountingEncoder>();
    auto* raw = inner.get();
    CachedSentenceEncoder c(std::move(inner), file);
    EXPECT_EQ(c.size(), 2u);
    c.encode("close it", v);
    EXPECT_EQ(raw->calls, 0);
    EXPECT_EQ(v[0], 8.0f);
    EXPECT_EQ(v[3], 8.75f);
  }
  {  // another encoder id: the file is not trusted
    auto inner = std::make_unique<CountingEncoder>();
    inner->id_ = "counting:v2";
    CachedSentenceEncoder c(std::move(inner), file);
    EXPECT_EQ(c.size(), 0u);
  }
  {  // a damaged file is ignored, then rewritten
    std::string b = read_file(file);
    b[b.size() / 2] ^= 1;
    write_file_atomic(file, b);
    auto inner = std::make_unique<CountingEncoder>();
    auto* raw = inner.get();
    CachedSentenceEncoder c(std::move(inner), file);
    EXPECT_EQ(c.size(), 0u);
    c.encode("x", v);
    EXPECT_EQ(raw->calls, 1);
    c.save();
  }
  CachedSentenceEncoder c(std::make_unique<CountingEncoder>(), file);  // the rewritten file loads
  EXPECT_EQ(c.size(), 1u);
}

TEST(UseLite, CachedEncoderGivesTheSameVector) {
  NEED_MODEL();
  TempDir t;
  const std::string file = t.path + "/use.emb";
  std::vector<float> a(512), b(512);
  enc->encode("press the green button", a.data());
  {
    CachedSentenceEncoder c(open_sentence_encoder(testing::model_dir_or_empty()), file);
    EXPECT_EQ(c.id(), enc->id());
    c.encode("press the green button", b.data());
    EXPECT_EQ(a, b);
  }
  CachedSentenceEncoder c(open_sentence_encoder(testing::model_dir_or_empty()), file);
  std::fill(b.begin(), b.end(), 0.0f);
  c.encode("press the green button", b.data());
  EXPECT_EQ(c.hits(), 1);
  EXPECT_EQ(a, b);
}

}  // namespace
}  // namespace mcil::use
