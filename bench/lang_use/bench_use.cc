// sentence encoder speed (Universal Sentence Encoder lite in C++):
//   BM_EncodeUncached/N: full text -> 512-d embedding of N-token sentences, nothing cached
//   BM_EncodeGolden: the 300 varied golden sentences in turn, uncached (the realistic mix)
//   BM_EncodeGoldenThreads/threads:K: the same from K threads at once on one encoder
//   BM_CachedLookup: a hit in CachedSentenceEncoder (what every repeat instruction costs)
//   BM_Tokenize: the tokenizer alone on a typical instruction
#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/atomic_file.h"
#include "lang/use/sentence_encoder.h"
#include "lang/use/use_lite.h"

namespace {
using mcil::use::UseLiteEncoder;

const std::string kDir = std::string(MCIL_SOURCE_DIR) + "/data/encoders/use-lite";

UseLiteEncoder* encoder() {
  static std::unique_ptr<UseLiteEncoder> e =
      std::filesystem::exists(kDir + "/model.json") ? std::make_unique<UseLiteEncoder>(kDir) : nullptr;
  return e.get();
}

std::vector<std::string> golden_texts() {
  const auto j =
      nlohmann::json::parse(mcil::read_file(std::string(MCIL_SOURCE_DIR) + "/lang/use/golden/sentences.json"));
  return j.at("sentences").get<std::vector<std::string>>();
}

void BM_EncodeUncached(benchmark::State& st) {
  auto* e = encoder();
  if (!e) return st.SkipWithError("no model: run deploy/fetch-encoder.sh");
  // a sentence of about N tokens: "open the drawer" is 3 pieces after the first.
  std::string text = "open";
  while (int(e->tokenizer().encode(text).size()) < st.range(0)) text += " the drawer";
  const auto ids = e->tokenizer().encode(text);
  std::vector<float> out(512);
  for (auto _ : st) {
    e->encode(text, out.data());
    benchmark::DoNotOptimize(out.data());
  }
  st.counters["tokens"] = double(ids.size());
  st.counters["sentences/s"] = benchmark::Counter(double(st.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_EncodeUncached)->Arg(4)->Arg(8)->Arg(16)->Arg(32)->Arg(128)->Unit(benchmark::kMillisecond);

void BM_EncodeGolden(benchmark::State& st) {
  auto* e = encoder();
  if (!e) return st.SkipWithError("no model: run deploy/fetch-encoder.sh");
  const auto texts = golden_texts();
  std::vector<float> out(512);
  size_t i = 0;
  for (auto _ : st) {
    e->encode(texts[i++ % texts.size()], out.data());
    benchmark::DoNotOptimize(out.data());
  }
  st.counters["sentences/s"] = benchmark::Counter(double(st.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_EncodeGolden)->Unit(benchmark::kMillisecond);

// the golden mix from 1 and 2 threads at once on one encoder, as `mcil run` embeds a TransferLangLfP
// run's instructions (an OpenMP loop: replay/batch_builder.cc embed_rows); wall time, sentences/s
// over all threads. Each call takes its own scratch, so threads do not wait for each other.
void BM_EncodeGoldenThreads(benchmark::State& st) {
  auto* e = encoder();
  if (!e) return st.SkipWithError("no model: run deploy/fetch-encoder.sh");
  const auto texts = golden_texts();
  std::vector<float> out(512);
  size_t i = size_t(st.thread_index());
  for (auto _ : st) {
    e->encode(texts[i % texts.size()], out.data());
    i += size_t(st.threads());
    benchmark::DoNotOptimize(out.data());
  }
  st.counters["sentences/s"] = benchmark::Counter(double(st.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_EncodeGoldenThreads)->Threads(1)->Threads(2)->UseRealTime()->Unit(benchmark::kMillisecond);

void BM_CachedLookup(benchmark::State& st) {
  if (!encoder()) return st.SkipWithError("no model: run deploy/fetch-encoder.sh");
  mcil::CachedSentenceEncoder c(mcil::open_sentence_encoder(kDir));
  const auto texts = golden_texts();
  std::vector<float> out(512);
  for (const auto& t : texts) c.encode(t, out.data());  // warm
  size_t i = 0;
  for (auto _ : st) {
    c.encode(texts[i++ % texts.size()], out.data());
    benchmark::DoNotOptimize(out.data());
  }
  st.counters["lookups/s"] = benchmark::Counter(double(st.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_CachedLookup);

void BM_Tokenize(benchmark::State& st) {
  auto* e = encoder();
  if (!e) return st.SkipWithError("no model: run deploy/fetch-encoder.sh");
  for (auto _ : st) benchmark::DoNotOptimize(e->tokenizer().encode("rotate the blue block to the left"));
}
BENCHMARK(BM_Tokenize);

}  // namespace

BENCHMARK_MAIN();
