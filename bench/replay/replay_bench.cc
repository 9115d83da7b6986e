// windows/s read from shards: sample a window (Algorithm 2), copy its states, actions (and
// pixels) into a preallocated batch slot, as a loader does. Synthetic shards in $TMPDIR.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <vector>

#include "replay/shard.h"
#include "replay/windows.h"

namespace {

namespace fs = std::filesystem;
using namespace mcil::replay;

// a directory of `shards` shards of `frames` frames each; made once per configuration.
std::string make_shards(int shards, int frames, int image) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_bench_replay_" + std::to_string(::getpid()) + "_" +
                                                    std::to_string(image) + "_" + std::to_string(frames));
  if (fs::exists(dir)) return dir.string();
  std::vector<float> s(kShardStateDim), a(kShardActionDim);
  std::vector<uint8_t> px(size_t(image) * image * 3);
  for (int k = 0; k < shards; ++k) {
    ShardWriter w((dir / ("play-" + std::to_string(k) + ".shard")).string(), image);
    for (int t = 0; t < frames; ++t) {
      for (int i = 0; i < kShardStateDim; ++i) s[i] = float(t + i);
      for (int i = 0; i < kShardActionDim; ++i) a[i] = float(t - i);
      for (size_t i = 0; i < px.size(); ++i) px[i] = uint8_t(t + i);
      w.add_frame(s.data(), a.data(), image ? px.data() : nullptr);
    }
    w.end_episode({});
    w.finish({});
  }
  return dir.string();
}

struct Cleanup {
  ~Cleanup() {
    for (const auto& e : fs::directory_iterator(fs::temp_directory_path()))
      if (e.path().filename().string().rfind("mcil_bench_replay_" + std::to_string(::getpid()), 0) == 0)
        fs::remove_all(e.path());
  }
} cleanup;

// args: image side (0 = states only). a batch of 32 windows of 16..32 frames, padded to 32.
void BM_WindowRead(benchmark::State& st) {
  const int image = static_cast<int>(st.range(0));
  const int frames = image ? 3000 : 9000, shards = image ? 2 : 4;
  ShardSet set = ShardSet::open_dir(make_shards(shards, frames, image));
  WindowSampler ws(set, 16, 32, 1);
  constexpr int B = 32, Tm = 32;
  const size_t P = size_t(image) * image * 3;
  std::vector<float> states(size_t(B) * Tm * kShardStateDim), actions(size_t(B) * Tm * kShardActionDim);  // [B][T][C]
  std::vector<uint8_t> pixels(size_t(B) * Tm * P);  // [B][T][H][W][3]
  int64_t windows = 0;
  for (auto _ : st) {
    for (int b = 0; b < B; ++b) {
      const Window w = ws.sample();
      const FrameSpan sp = set.frames(size_t(w.episode), w.start, w.length);
      std::memcpy(&states[size_t(b) * Tm * kShardStateDim], sp.states,
                  size_t(w.length) * kShardStateDim * sizeof(float));
      std::memcpy(&actions[size_t(b) * Tm * kShardActionDim], sp.actions,
                  size_t(w.length) * kShardActionDim * sizeof(float));
      if (image) std::memcpy(&pixels[size_t(b) * Tm * P], sp.pixels, size_t(w.length) * P);
    }
    benchmark::DoNotOptimize(states.data());
    benchmark::DoNotOptimize(pixels.data());
    windows += B;
  }
  st.counters["windows/s"] = benchmark::Counter(double(windows), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_WindowRead)->Arg(0)->Arg(64)->Unit(benchmark::kMicrosecond);

// opening a shard directory (mmap + header + states/actions checksums).
void BM_OpenSet(benchmark::State& st) {
  const std::string dir = make_shards(4, 9000, 0);
  for (auto _ : st) benchmark::DoNotOptimize(ShardSet::open_dir(dir).total_frames());
}
BENCHMARK(BM_OpenSet)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
