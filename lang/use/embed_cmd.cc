// `mcil embed`: embeds texts with the pretrained sentence encoder and prints a summary of each.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <vector>

#include "common/flags.h"
#include "lang/use/sentence_encoder.h"
#include "lang/use/use_lite.h"

namespace mcil {

int cmd_embed(int argc, char** argv) {
  Flags f("embed", "Embed each TEXT with the pretrained sentence encoder; print norm, first values, timing.");
  f.add("model-dir", default_encoder_dir(), "encoder directory (deploy/fetch-encoder.sh fills data/encoders/use-lite)");
  f.add("cache", "", "embedding cache file (kept between runs; keyed by encoder id + text)");
  f.add("values", "8", "how many leading values to print");
  f.add_bool("full", "print all values (one line per text, space-separated)");
  if (!f.parse(argc, argv)) return 0;
  if (f.positional().empty()) throw FlagError("mcil embed: give at least one TEXT (see --help)");
  const auto t0 = std::chrono::steady_clock::now();
  auto base = open_sentence_encoder(f.str("model-dir"));
  const auto* use = dynamic_cast<use::UseLiteEncoder*>(base.get());
  std::vector<std::vector<int>> ids;
  if (use)
    for (const auto& t : f.positional()) ids.push_back(use->tokenizer().encode(t));
  CachedSentenceEncoder enc(std::move(base), f.str("cache"));
  const double load_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::printf("encoder %s (dim %d), loaded in %.1f ms, cache %zu entries\n", enc.id().c_str(), enc.dim(), load_ms,
              enc.size());
  const int nv = int(std::min<int64_t>(f.i64("values"), enc.dim()));
  std::vector<float> v(size_t(enc.dim()));
  for (size_t i = 0; i < f.positional().size(); ++i) {
    const std::string& text = f.positional()[i];
    const int64_t hits = enc.hits();
    const auto a = std::chrono::steady_clock::now();
    enc.encode(text, v.data());
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - a).count();
    double n2 = 0;
    for (float x : v) n2 += double(x) * x;
    std::printf("\"%s\": %zu tokens, %.3f ms%s, norm %.6f, values", text.c_str(), use ? ids[i].size() : size_t(0), ms,
                enc.hits() > hits ? " (cached)" : "", std::sqrt(n2));
    const int shown = f.on("full") ? enc.dim() : nv;
    for (int k = 0; k < shown; ++k) std::printf(" %.6f", v[size_t(k)]);
    std::printf("\n");
  }
  enc.save();
  return 0;
}

}  // namespace mcil
