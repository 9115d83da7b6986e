// "no allocation inside a training step after the first" (issue 3): this test binary replaces
// the C allocator (malloc, calloc, realloc, the aligned variants; operator new and Eigen's
// aligned_malloc both end there, and so does libgomp), counts every allocation made while
// counting is on, and requires training steps 2..N of the cpu-config model (state and 64x64
// pixels, two context datasets, small batches of varying lengths, 2 OpenMP threads) to make
// none.
#include <gtest/gtest.h>
#include <omp.h>

#include <atomic>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "model/model.h"
#include "model/trainer.h"
#include "proto/config.h"
#include "tests/model/test_util.h"

extern "C" {
void* __libc_malloc(size_t n);
void* __libc_calloc(size_t n, size_t m);
void* __libc_realloc(void* p, size_t n);
void* __libc_memalign(size_t align, size_t n);
void __libc_free(void* p);
}

namespace {
std::atomic<bool> g_counting{false};
std::atomic<uint64_t> g_allocs{0}, g_bytes{0};
// debugging aid: MCIL_ALLOC_TRAP=k raises SIGTRAP at the k-th counted allocation, so that
// `gdb -batch -ex run -ex bt --args test_model_alloc` shows who allocates.
uint64_t g_trap_at = [] {
  const char* e = std::getenv("MCIL_ALLOC_TRAP");
  return e ? std::strtoull(e, nullptr, 10) : 0ull;
}();
inline void count(size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) {
    const uint64_t k = g_allocs.fetch_add(1, std::memory_order_relaxed) + 1;
    g_bytes.fetch_add(n, std::memory_order_relaxed);
    if (k == g_trap_at) std::raise(SIGTRAP);
  }
}
// keeps the allocations of the allocator self-test from being optimised away
void* volatile g_sink;
}  // namespace

extern "C" {
void* malloc(size_t n) {
  count(n);
  return __libc_malloc(n);
}
void* calloc(size_t n, size_t m) {
  count(n * m);
  return __libc_calloc(n, m);
}
void* realloc(void* p, size_t n) {
  count(n);
  return __libc_realloc(p, n);
}
void free(void* p) { __libc_free(p); }
void* memalign(size_t align, size_t n) {
  count(n);
  return __libc_memalign(align, n);
}
void* aligned_alloc(size_t align, size_t n) {
  count(n);
  return __libc_memalign(align, n);
}
int posix_memalign(void** out, size_t align, size_t n) {
  count(n);
  void* p = __libc_memalign(align, n);
  if (!p) return ENOMEM;
  *out = p;
  return 0;
}
}

namespace mcil::model {
namespace {

struct Counted {
  uint64_t allocs, bytes;
};
template <class Fn>
Counted counted(Fn&& fn) {
  g_allocs = 0, g_bytes = 0;
  g_counting = true;
  fn();
  g_counting = false;
  return {g_allocs.load(), g_bytes.load()};
}

TEST(CountingAllocator, SeesNewMallocAndVectorGrowth) {
  // the counter itself must work, or the zero below would prove nothing
  Counted c = counted([] {
    auto* p = new int[100];
    g_sink = p;
    std::vector<float> v(1000);
    g_sink = v.data();
    void* m = std::malloc(64);
    g_sink = m;
    delete[] p;
    std::free(m);
  });
  EXPECT_EQ(c.allocs, 3u);
  EXPECT_GE(c.bytes, 400u + 4000u + 64u);
}

// the cpu config (mlp/rnn 256, plan 32, 10 mixtures, 256 bins) at a small batch: B sequences
// of up to T steps, lengths varying from step to step, two datasets (obs goal + scratch
// language), 2 threads.
void check_steps_do_not_allocate(const std::string& obs) {
  omp_set_num_threads(2);
  proto::Config cfg = load_config("cpu", {"model.obs=" + obs, "sim.image_size=64"});
  cfg.mutable_train()->clear_datasets();
  auto* d0 = cfg.mutable_train()->add_datasets();
  d0->set_name("play_goal");
  d0->set_goal(obs == "pixels" ? "image" : "state");
  auto* d1 = cfg.mutable_train()->add_datasets();
  d1->set_name("play_lang");
  d1->set_goal("lang_scratch");
  const ModelDims d = dims_from_config(cfg);
  Model m(d, 1);
  Trainer tr(m, cfg.train());
  const int B = 4, T = 8, L = 6, steps = 5;
  nn::Rng rng(3);
  std::vector<Batch> goal, lang;  // made before counting: one pair per step
  for (int s = 0; s < steps; ++s) {
    goal.push_back(testing::random_batch(d, GoalKind::kObs, B, T, L, rng));
    lang.push_back(testing::random_batch(d, GoalKind::kLangScratch, B, T, L, rng));
  }
  const Batch* first[2] = {&goal[0], &lang[0]};
  const double loss0 = tr.step(first, 2).loss;  // the first step sizes every workspace
  ASSERT_TRUE(std::isfinite(loss0));
  double loss = 0;
  Counted c = counted([&] {
    for (int s = 1; s < steps; ++s) {
      const Batch* bs[2] = {&goal[s], &lang[s]};
      loss += tr.step(bs, 2).loss;
    }
  });
  EXPECT_TRUE(std::isfinite(loss));
  EXPECT_EQ(c.allocs, 0u) << obs << ": training steps 2.." << steps << " made " << c.allocs << " allocations, "
                          << c.bytes << " bytes";
  EXPECT_EQ(c.bytes, 0u);
}

TEST(TrainingStep, StateModelDoesNotAllocateAfterTheFirstStep) { check_steps_do_not_allocate("state"); }
TEST(TrainingStep, PixelModelDoesNotAllocateAfterTheFirstStep) { check_steps_do_not_allocate("pixels"); }

}  // namespace
}  // namespace mcil::model
