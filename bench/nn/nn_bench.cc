// forward+backward of linear and LSTM layers at the `cpu` (256 units) and `paper` (2048 units)
// sizes, float. args: units H, sequences B, steps T; linear runs on B*T rows, H -> H.
//   ./bench_nn --benchmark_filter=Lstm
#include <benchmark/benchmark.h>

#include <vector>

#include "nn/layers.h"

namespace mcil::nn {
namespace {

std::vector<float> randn(size_t n, uint64_t seed, double std) {
  std::vector<float> v(n);
  Rng(seed).fill_normal(v.data(), n, 0.0, std);
  return v;
}

void BM_Linear(benchmark::State& st) {
  const int H = st.range(0), R = st.range(1) * st.range(2);
  auto x = randn(size_t(R) * H, 1, 1), w = randn(size_t(H) * H, 2, 0.02), b = randn(H, 3, 0.1);
  std::vector<float> out(size_t(R) * H), dx(x.size()), dw(w.size()), db(H);
  auto dout = randn(out.size(), 4, 1);
  auto step = [&] {
    linear_forward(out.data(), x.data(), w.data(), b.data(), R, H, H);
    linear_backward(dx.data(), dw.data(), db.data(), dout.data(), x.data(), w.data(), R, H, H);
    benchmark::DoNotOptimize(dx.data());
  };
  step();  // warm-up: first touch of every buffer happens outside the timing
  for (auto _ : st) step();
  st.counters["GFLOP/s"] = benchmark::Counter(6.0 * R * H * H * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_LstmForward(benchmark::State& st) {
  const int H = st.range(0), B = st.range(1), T = st.range(2), C = H;
  auto x = randn(size_t(B) * T * C, 1, 1), wih = randn(4ull * H * C, 2, 0.02), whh = randn(4ull * H * H, 3, 0.02),
       b = randn(4 * H, 4, 0.1);
  std::vector<float> out(size_t(B) * T * H);
  LstmWork<float> wk;
  const LstmDims d{.B = B, .T = T, .C = C, .H = H};
  auto step = [&] {
    lstm_forward(out.data(), nullptr, nullptr, wk, x.data(), nullptr, nullptr, nullptr, wih.data(), whh.data(),
                 b.data(), d);
    benchmark::DoNotOptimize(out.data());
  };
  step();  // warm-up: first touch of every buffer happens outside the timing
  for (auto _ : st) step();
  st.counters["seq_steps/s"] = benchmark::Counter(double(B) * T, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_LstmForwardBackward(benchmark::State& st) {
  const int H = st.range(0), B = st.range(1), T = st.range(2), C = H;
  auto x = randn(size_t(B) * T * C, 1, 1), wih = randn(4ull * H * C, 2, 0.02), whh = randn(4ull * H * H, 3, 0.02),
       b = randn(4 * H, 4, 0.1);
  std::vector<float> out(size_t(B) * T * H), dx(x.size()), dwih(wih.size()), dwhh(whh.size()), db(b.size());
  auto dout = randn(out.size(), 5, 1);
  // variable lengths as in relabeled windows (T/2..T)
  std::vector<int32_t> lens(B);
  for (int i = 0; i < B; i++) lens[i] = T - (i * (T / 2)) / B;
  LstmWork<float> wk;
  const LstmDims d{.B = B, .T = T, .C = C, .H = H};
  auto step = [&] {
    lstm_forward(out.data(), nullptr, nullptr, wk, x.data(), lens.data(), nullptr, nullptr, wih.data(), whh.data(),
                 b.data(), d);
    lstm_backward(dx.data(), nullptr, nullptr, dwih.data(), dwhh.data(), db.data(), wk, dout.data(), nullptr, nullptr,
                  x.data(), lens.data(), wih.data(), whh.data(), d);
    benchmark::DoNotOptimize(dx.data());
  };
  step();  // warm-up: first touch of every buffer happens outside the timing
  for (auto _ : st) step();
  st.counters["seq_steps/s"] = benchmark::Counter(double(B) * T, benchmark::Counter::kIsIterationInvariantRate);
}

// the action head: B*T rows x 8 action dims x K = 10 components over 256 bins.
void BM_LogisticMixture(benchmark::State& st) {
  const int R = st.range(0), A = 8, K = 10, NB = 256;
  auto P = randn(size_t(R) * A * 3 * K, 1, 0.5);
  std::vector<int32_t> target(size_t(R) * A);
  Rng rng(2);
  for (auto& t : target) t = int32_t(rng.next_u64() % NB);
  std::vector<float> lp(target.size()), dP(P.size());
  std::vector<float> g(target.size(), 1.0f);
  auto step = [&] {
    logistic_mixture_forward(lp.data(), P.data(), target.data(), R, A, K, NB);
    logistic_mixture_backward(dP.data(), g.data(), P.data(), target.data(), R, A, K, NB);
    benchmark::DoNotOptimize(dP.data());
  };
  step();  // warm-up: first touch of every buffer happens outside the timing
  for (auto _ : st) step();
  st.counters["rows/s"] = benchmark::Counter(R, benchmark::Counter::kIsIterationInvariantRate);
}

// the paper's vision stack on 64x64 RGB: conv 32@8x8/4, 64@4x4/2, 64@3x3/1 (+relu), spatial
// softmax; forward+backward (no input gradient for the first layer). arg: frames.
void BM_VisionConvs(benchmark::State& st) {
  const int N = st.range(0);
  Conv2dShape s1{.B = N, .H = 64, .W = 64, .C = 3, .OC = 32, .KH = 8, .KW = 8, .stride = 4};
  Conv2dShape s2{.B = N, .H = s1.OH(), .W = s1.OW(), .C = 32, .OC = 64, .KH = 4, .KW = 4, .stride = 2};
  Conv2dShape s3{.B = N, .H = s2.OH(), .W = s2.OW(), .C = 64, .OC = 64, .KH = 3, .KW = 3, .stride = 1};
  auto img = randn(size_t(N) * 64 * 64 * 3, 1, 1);
  auto w1 = randn(s1.weight_size(), 2, 0.05), w2 = randn(s2.weight_size(), 3, 0.05),
       w3 = randn(s3.weight_size(), 4, 0.05);
  std::vector<float> b1(32), b2(64), b3(64), dw1(w1.size()), dw2(w2.size()), dw3(w3.size()), db1(32), db2(64), db3(64);
  std::vector<float> a1(s1.out_size()), a2(s2.out_size()), a3(s3.out_size());
  Conv2dWork<float> c1, c2, c3;
  std::vector<float> d1(a1.size()), d2(a2.size()), d3(a3.size()), g1(a1.size()), g2(a2.size());
  const int HW = s3.OH() * s3.OW();
  std::vector<float> feat(size_t(N) * 128), probs(size_t(N) * HW * 64);
  auto dfeat = randn(feat.size(), 5, 1);
  auto step = [&] {
    conv2d_forward(a1.data(), c1, img.data(), w1.data(), b1.data(), s1);
    relu_forward(a1.data(), a1.data(), a1.size());
    conv2d_forward(a2.data(), c2, a1.data(), w2.data(), b2.data(), s2);
    relu_forward(a2.data(), a2.data(), a2.size());
    conv2d_forward(a3.data(), c3, a2.data(), w3.data(), b3.data(), s3);
    spatial_softmax_forward(feat.data(), probs.data(), a3.data(), N, s3.OH(), s3.OW(), 64);
    // gradients as a model would run them: zero, then accumulate (g*: wrt relu outputs)
    std::fill(d3.begin(), d3.end(), 0.f);
    std::fill(g2.begin(), g2.end(), 0.f);
    std::fill(d2.begin(), d2.end(), 0.f);
    std::fill(g1.begin(), g1.end(), 0.f);
    std::fill(d1.begin(), d1.end(), 0.f);
    spatial_softmax_backward(d3.data(), dfeat.data(), probs.data(), N, s3.OH(), s3.OW(), 64);
    conv2d_backward(g2.data(), dw3.data(), db3.data(), c3, d3.data(), a2.data(), w3.data(), s3);
    relu_backward(d2.data(), a2.data(), g2.data(), d2.size());
    conv2d_backward(g1.data(), dw2.data(), db2.data(), c2, d2.data(), a1.data(), w2.data(), s2);
    relu_backward(d1.data(), a1.data(), g1.data(), d1.size());
    conv2d_backward<float>(nullptr, dw1.data(), db1.data(), c1, d1.data(), img.data(), w1.data(), s1);
    benchmark::DoNotOptimize(dw1.data());
  };
  step();  // warm-up: first touch of every buffer happens outside the timing
  for (auto _ : st) step();
  st.counters["frames/s"] = benchmark::Counter(N, benchmark::Counter::kIsIterationInvariantRate);
}

// {H, B, T}: cpu = 256 units, 32 x 32; paper = 2048 units, 64 x 32
// {1024, 32, 32}: three 1024^3 GEMMs, the machine's GEMM peak through the layers' own GEMM
// (the figure the learner's GFLOP/s is set against, BENCHMARKS.md).
BENCHMARK(BM_Linear)
    ->Args({256, 32, 32})
    ->Args({1024, 32, 32})
    ->Args({2048, 64, 32})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_LstmForward)->Args({256, 32, 32})->Args({2048, 64, 32})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_LstmForwardBackward)
    ->Args({256, 32, 32})
    ->Args({2048, 64, 32})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_LogisticMixture)->Arg(1024)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_VisionConvs)->Arg(256)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace mcil::nn

BENCHMARK_MAIN();
