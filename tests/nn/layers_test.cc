// finite-difference checks (double) for every layer in nn/layers.h, plus behaviour checks.
// tolerance: tests/nn/gradcheck.h (max err < 1e-6 with central differences, h = 1e-5).
#include "nn/layers.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "nn/threads.h"
#include "tests/nn/gradcheck.h"

namespace mcil::nn {
namespace {

using test::dot;
using test::fd_max_err;
using test::randn;
using V = std::vector<double>;

// ------------------------------------------------------------------ linear
TEST(Linear, GradientsMatchFiniteDifferences) {
  const int B = 3, C = 4, OC = 5;
  V x = randn(B * C, 1), w = randn(OC * C, 2), b = randn(OC, 3), r = randn(B * OC, 4);
  V out(B * OC);
  auto loss = [&] {
    linear_forward(out.data(), x.data(), w.data(), b.data(), B, C, OC);
    return dot(out.data(), r.data(), out.size());
  };
  loss();
  V dx(x.size()), dw(w.size()), db(b.size());
  linear_backward(dx.data(), dw.data(), db.data(), r.data(), x.data(), w.data(), B, C, OC);
  fd_max_err("dx", x.data(), dx.data(), x.size(), loss);
  fd_max_err("dw", w.data(), dw.data(), w.size(), loss);
  fd_max_err("db", b.data(), db.data(), b.size(), loss);
}

TEST(Linear, BackwardAccumulatesAndMatchesDirectFormula) {
  const int B = 2, C = 3, OC = 2;
  V x = randn(B * C, 5), w = randn(OC * C, 6), b = randn(OC, 7), out(B * OC);
  linear_forward(out.data(), x.data(), w.data(), b.data(), B, C, OC);
  for (int i = 0; i < B; i++)
    for (int o = 0; o < OC; o++) {
      double s = b[o];
      for (int c = 0; c < C; c++) s += x[i * C + c] * w[o * C + c];
      EXPECT_NEAR(out[i * OC + o], s, 1e-12);
    }
  V r = randn(B * OC, 8), dw1(w.size()), dw2(w.size());
  linear_backward<double>(nullptr, dw1.data(), nullptr, r.data(), x.data(), w.data(), B, C, OC);
  linear_backward<double>(nullptr, dw2.data(), nullptr, r.data(), x.data(), w.data(), B, C, OC);
  linear_backward<double>(nullptr, dw2.data(), nullptr, r.data(), x.data(), w.data(), B, C, OC);
  for (size_t i = 0; i < w.size(); i++) EXPECT_NEAR(dw2[i], 2 * dw1[i], 1e-12);
  // no bias
  linear_forward<double>(out.data(), x.data(), w.data(), nullptr, B, C, OC);
  EXPECT_NEAR(out[0], x[0] * w[0] + x[1] * w[1] + x[2] * w[2], 1e-12);
}

// ------------------------------------------------------------------ activations
void check_activation(const char* name, void (*fwd)(double*, const double*, size_t),
                      void (*bwd)(double*, const double*, const double*, size_t), bool uses_out) {
  const size_t N = 40;
  V x = randn(N, 11, 2.0), r = randn(N, 12), out(N);
  for (auto& v : x)
    if (std::abs(v) < 0.05) v += 0.1;  // keep away from relu's kink
  auto loss = [&] {
    fwd(out.data(), x.data(), N);
    return dot(out.data(), r.data(), N);
  };
  loss();
  V dx(N);
  bwd(dx.data(), uses_out ? out.data() : x.data(), r.data(), N);
  fd_max_err(name, x.data(), dx.data(), N, loss);
}

TEST(Activations, GradientsMatchFiniteDifferences) {
  check_activation("relu", relu_forward<double>, relu_backward<double>, true);
  check_activation("tanh", tanh_forward<double>, tanh_backward<double>, true);
  check_activation("sigmoid", sigmoid_forward<double>, sigmoid_backward<double>, true);
  check_activation("softplus", softplus_forward<double>, softplus_backward<double>, false);
}

TEST(Activations, SoftplusIsStableForLargeInputs) {
  double x[3] = {-800, 0, 800}, y[3];
  softplus_forward(y, x, 3);
  EXPECT_NEAR(y[0], 0, 1e-300);
  EXPECT_NEAR(y[1], std::log(2.0), 1e-15);
  EXPECT_DOUBLE_EQ(y[2], 800);
  float xf[2] = {-100.f, 100.f}, yf[2];
  sigmoid_forward(yf, xf, 2);
  EXPECT_TRUE(std::isfinite(yf[0]) && std::isfinite(yf[1]));
}

// ------------------------------------------------------------------ concat
TEST(Concat, ForwardLayoutAndGradientsWithBroadcast) {
  const int T = 3, Bs = 2, B = Bs * T;  // 2 sequences x 3 steps
  V a = randn(B * 2, 21), z = randn(Bs * 3, 22), r = randn(B * 5, 23), out(B * 5);
  auto loss = [&] {
    concat_forward<double>(out.data(), {{a.data(), 2}, {z.data(), 3, T}}, B);
    return dot(out.data(), r.data(), out.size());
  };
  loss();
  EXPECT_EQ(out[4 * 5 + 0], a[4 * 2 + 0]);
  EXPECT_EQ(out[4 * 5 + 3], z[1 * 3 + 1]);  // row 4 is sequence 1
  V da(a.size()), dz(z.size());
  concat_backward<double>({{da.data(), 2}, {dz.data(), 3, T}}, r.data(), B);
  fd_max_err("da", a.data(), da.data(), a.size(), loss);
  fd_max_err("dz", z.data(), dz.data(), z.size(), loss);
  EXPECT_THROW(concat_forward<double>(out.data(), {{z.data(), 3, 4}}, B), std::invalid_argument);
}

// ------------------------------------------------------------------ conv2d
void check_conv(Conv2dShape s, uint64_t seed) {
  V x = randn(size_t(s.B) * s.H * s.W * s.C, seed), w = randn(s.weight_size(), seed + 1, 0.3),
    b = randn(s.OC, seed + 2), r = randn(s.out_size(), seed + 3);
  V out(s.out_size());
  Conv2dWork<double> work;
  auto loss = [&] {
    conv2d_forward(out.data(), work, x.data(), w.data(), b.data(), s);
    return dot(out.data(), r.data(), out.size());
  };
  loss();
  V dx(x.size()), dw(w.size()), db(b.size());
  conv2d_backward(dx.data(), dw.data(), db.data(), work, r.data(), x.data(), w.data(), s);
  fd_max_err("conv dx", x.data(), dx.data(), x.size(), loss);
  fd_max_err("conv dw", w.data(), dw.data(), w.size(), loss);
  fd_max_err("conv db", b.data(), db.data(), b.size(), loss);
}

TEST(Conv2d, GradientsMatchFiniteDifferences) {
  check_conv({.B = 2, .H = 7, .W = 6, .C = 3, .OC = 4, .KH = 3, .KW = 3, .stride = 2, .pad = 1}, 31);
  // the paper's three layers in miniature: 8x8/4, 4x4/2, 3x3/1
  check_conv({.B = 1, .H = 16, .W = 16, .C = 3, .OC = 2, .KH = 8, .KW = 8, .stride = 4}, 41);
  check_conv({.B = 2, .H = 7, .W = 7, .C = 4, .OC = 3, .KH = 4, .KW = 4, .stride = 2}, 51);
  check_conv({.B = 2, .H = 4, .W = 5, .C = 3, .OC = 2, .KH = 3, .KW = 3, .stride = 1}, 61);
}

TEST(Conv2d, MatchesDirectConvolution) {
  Conv2dShape s{.B = 2, .H = 6, .W = 5, .C = 2, .OC = 3, .KH = 3, .KW = 2, .stride = 2, .pad = 1};
  V x = randn(2 * 6 * 5 * 2, 71), w = randn(s.weight_size(), 72), b = randn(3, 73);
  V out(s.out_size());
  Conv2dWork<double> work;
  conv2d_forward(out.data(), work, x.data(), w.data(), b.data(), s);
  for (int n = 0; n < s.B; n++)
    for (int oh = 0; oh < s.OH(); oh++)
      for (int ow = 0; ow < s.OW(); ow++)
        for (int o = 0; o < s.OC; o++) {
          double acc = b[o];
          for (int kh = 0; kh < s.KH; kh++)
            for (int kw = 0; kw < s.KW; kw++)
              for (int c = 0; c < s.C; c++) {
                int ih = oh * 2 - 1 + kh, iw = ow * 2 - 1 + kw;
                if (ih < 0 || ih >= s.H || iw < 0 || iw >= s.W) continue;
                acc += x[((n * s.H + ih) * s.W + iw) * s.C + c] * w[((o * s.KH + kh) * s.KW + kw) * s.C + c];
              }
          EXPECT_NEAR(out[((n * s.OH() + oh) * s.OW() + ow) * s.OC + o], acc, 1e-12);
        }
  Conv2dShape bad = s;
  bad.KH = 20;
  EXPECT_THROW(conv2d_forward(out.data(), work, x.data(), w.data(), b.data(), bad), std::invalid_argument);
  EXPECT_THROW(conv2d_backward(out.data(), w.data(), b.data(), work, out.data(), x.data(), w.data(), bad),
               std::invalid_argument);
}

// a batch of many blocks (several threads, per-thread dW partials) equals the same images one at
// a time (one block each); the uint8 path equals the float path on pixels * scale.
TEST(Conv2d, BlockedBatchEqualsImageByImage) {
  Conv2dShape s{.B = 90, .H = 16, .W = 16, .C = 3, .OC = 4, .KH = 8, .KW = 8, .stride = 4};
  ASSERT_LT(Conv2dWork<double>::block(s), s.B / 2) << "the test needs several blocks";
  V x = randn(s.in_size(), 81), w = randn(s.weight_size(), 82), b = randn(s.OC, 83), r = randn(s.out_size(), 84);
  V out(s.out_size()), dx(x.size()), dw(w.size()), db(b.size());
  Conv2dWork<double> work;
  conv2d_forward(out.data(), work, x.data(), w.data(), b.data(), s);
  conv2d_backward(dx.data(), dw.data(), db.data(), work, r.data(), x.data(), w.data(), s);
  Conv2dShape one = s;
  one.B = 1;
  const size_t in1 = one.in_size(), out1 = one.out_size();
  V o1(out1), dx1(in1), dw1(w.size()), db1(b.size());
  Conv2dWork<double> w1;
  double err_out = 0, err_dx = 0;
  for (int n = 0; n < s.B; n++) {
    std::fill(dx1.begin(), dx1.end(), 0.0);
    conv2d_forward(o1.data(), w1, x.data() + n * in1, w.data(), b.data(), one);
    conv2d_backward(dx1.data(), dw1.data(), db1.data(), w1, r.data() + n * out1, x.data() + n * in1, w.data(), one);
    for (size_t i = 0; i < out1; i++) err_out = std::max(err_out, std::abs(o1[i] - out[n * out1 + i]));
    for (size_t i = 0; i < in1; i++) err_dx = std::max(err_dx, std::abs(dx1[i] - dx[n * in1 + i]));
  }
  EXPECT_LT(err_out, 1e-12);
  EXPECT_LT(err_dx, 1e-12);
  for (size_t i = 0; i < w.size(); i++) EXPECT_NEAR(dw1[i], dw[i], 1e-9 * (1 + std::abs(dw[i])));
  for (int i = 0; i < s.OC; i++) EXPECT_NEAR(db1[i], db[i], 1e-9 * (1 + std::abs(db[i])));

  std::vector<uint8_t> px(s.in_size());
  Rng rng(85);
  for (auto& v : px) v = uint8_t(rng.next_u64());
  const double scale = 1.0 / 255.0;
  V xf(px.size());
  for (size_t i = 0; i < px.size(); i++) xf[i] = double(px[i]) * scale;
  V of(out.size()), ou(out.size()), dwf(w.size()), dbf(b.size()), dwu(w.size()), dbu(b.size());
  conv2d_forward(of.data(), work, xf.data(), w.data(), b.data(), s);
  conv2d_forward_u8(ou.data(), work, px.data(), scale, w.data(), b.data(), s);
  EXPECT_EQ(of, ou);
  conv2d_backward<double>(nullptr, dwf.data(), dbf.data(), work, r.data(), xf.data(), w.data(), s);
  conv2d_backward_u8(dwu.data(), dbu.data(), work, r.data(), px.data(), scale, s);
  EXPECT_EQ(dwf, dwu);
  EXPECT_EQ(dbf, dbu);
}

// ------------------------------------------------------------------ spatial softmax
TEST(SpatialSoftmax, GradientsAndExpectedCoordinates) {
  const int B = 2, H = 3, W = 4, C = 3;
  V x = randn(B * H * W * C, 81), r = randn(B * 2 * C, 82), out(B * 2 * C), p(B * H * W * C);
  auto loss = [&] {
    spatial_softmax_forward(out.data(), p.data(), x.data(), B, H, W, C);
    return dot(out.data(), r.data(), out.size());
  };
  loss();
  V dx(x.size());
  spatial_softmax_backward(dx.data(), r.data(), p.data(), B, H, W, C);
  fd_max_err("spatial softmax dx", x.data(), dx.data(), x.size(), loss);
  // a sharp peak at (h=2, w=1) gives coordinates (x=-1+2/3, y=1)
  V y(H * W * 1, 0.0);
  y[2 * W + 1] = 50;
  V o(2), pp(H * W);
  spatial_softmax_forward(o.data(), pp.data(), y.data(), 1, H, W, 1);
  EXPECT_NEAR(o[0], -1 + 2.0 / 3, 1e-9);
  EXPECT_NEAR(o[1], 1, 1e-9);
}

// ------------------------------------------------------------------ embedding
TEST(EmbeddingMean, GradientsPaddingAndErrors) {
  const int V_ = 7, E = 3, B = 3, L = 4;
  V table = randn(V_ * E, 91), r = randn(B * E, 92), out(B * E);
  std::vector<int32_t> tok = {1, 2, 2, 6, 0, 5, 99, 99, 3, 3, 3, 3};  // 99: padding, never read
  std::vector<int32_t> lens = {4, 2, 0};
  auto loss = [&] {
    embedding_mean_forward(out.data(), tok.data(), lens.data(), table.data(), B, L, V_, E);
    return dot(out.data(), r.data(), out.size());
  };
  loss();
  EXPECT_NEAR(out[E + 1], (table[0 * E + 1] + table[5 * E + 1]) / 2, 1e-12);
  EXPECT_EQ(out[2 * E], 0.0);
  V dt(table.size());
  embedding_mean_backward(dt.data(), r.data(), tok.data(), lens.data(), B, L, V_, E);
  fd_max_err("embedding dtable", table.data(), dt.data(), table.size(), loss);
  tok[1] = 7;
  EXPECT_THROW(loss(), std::out_of_range);
  tok[1] = 2;
  lens[0] = 5;
  EXPECT_THROW(loss(), std::out_of_range);
}

// ------------------------------------------------------------------ LSTM
struct LstmCase {
  LstmDims d;
  std::vector<int32_t> lens;
  bool use_h0;
};

void check_lstm(const LstmCase& k, uint64_t seed) {
  const LstmDims d = k.d;
  const int B = d.B, T = d.T, C = d.C, H = d.H;
  V x = randn(B * T * C, seed), wih = randn(4 * H * C, seed + 1, 0.5), whh = randn(4 * H * H, seed + 2, 0.5),
    b = randn(4 * H, seed + 3, 0.5), h0 = randn(B * H, seed + 4), c0 = randn(B * H, seed + 5);
  V r = randn(B * T * H, seed + 6), rh = randn(B * H, seed + 7), rc = randn(B * H, seed + 8);
  V out(B * T * H), hn(B * H), cn(B * H);
  const int32_t* lens = k.lens.empty() ? nullptr : k.lens.data();
  LstmWork<double> wk;
  auto loss = [&] {
    lstm_forward(out.data(), hn.data(), cn.data(), wk, x.data(), lens, k.use_h0 ? h0.data() : nullptr,
                 k.use_h0 ? c0.data() : nullptr, wih.data(), whh.data(), b.data(), d);
    return dot(out.data(), r.data(), out.size()) + dot(hn.data(), rh.data(), hn.size()) +
           dot(cn.data(), rc.data(), cn.size());
  };
  loss();
  V dx(x.size()), dwih(wih.size()), dwhh(whh.size()), db(b.size()), dh0(B * H), dc0(B * H);
  lstm_backward(dx.data(), dh0.data(), dc0.data(), dwih.data(), dwhh.data(), db.data(), wk, r.data(), rh.data(),
                rc.data(), x.data(), lens, wih.data(), whh.data(), d);
  const std::string tag = std::string(d.reverse ? "reverse" : "forward") + (lens ? " masked" : "");
  fd_max_err(tag + " dx", x.data(), dx.data(), x.size(), loss);
  fd_max_err(tag + " dw_ih", wih.data(), dwih.data(), wih.size(), loss);
  fd_max_err(tag + " dw_hh", whh.data(), dwhh.data(), whh.size(), loss);
  fd_max_err(tag + " db", b.data(), db.data(), b.size(), loss);
  if (k.use_h0) {
    fd_max_err(tag + " dh0", h0.data(), dh0.data(), h0.size(), loss);
    fd_max_err(tag + " dc0", c0.data(), dc0.data(), c0.size(), loss);
  }
}

TEST(Lstm, GradientsFullLength) { check_lstm({{.B = 2, .T = 3, .C = 3, .H = 4}, {}, false}, 101); }
TEST(Lstm, GradientsMaskedVariableLengthWithInitialState) {
  check_lstm({{.B = 4, .T = 5, .C = 3, .H = 4}, {5, 2, 0, 3}, true}, 111);
}
TEST(Lstm, GradientsReverseMasked) {
  check_lstm({{.B = 3, .T = 4, .C = 2, .H = 3, .reverse = true}, {4, 1, 3}, true}, 121);
}

// hand-rolled single step in PyTorch's formulation, gate order i, f, g, o
TEST(Lstm, OneStepMatchesPyTorchFormulas) {
  const int C = 2, H = 3;
  V x = randn(C, 131), wih = randn(4 * H * C, 132), whh = randn(4 * H * H, 133), b = randn(4 * H, 134),
    h0 = randn(H, 135), c0 = randn(H, 136), out(H), hn(H), cn(H);
  LstmWork<double> wk;
  lstm_forward(out.data(), hn.data(), cn.data(), wk, x.data(), nullptr, h0.data(), c0.data(), wih.data(), whh.data(),
               b.data(), {.B = 1, .T = 1, .C = C, .H = H});
  auto sig = [](double v) { return 1 / (1 + std::exp(-v)); };
  for (int j = 0; j < H; j++) {
    double pre[4];
    for (int gi = 0; gi < 4; gi++) {
      const int row = gi * H + j;
      pre[gi] = b[row];
      for (int c = 0; c < C; c++) pre[gi] += wih[row * C + c] * x[c];
      for (int k = 0; k < H; k++) pre[gi] += whh[row * H + k] * h0[k];
    }
    const double c = sig(pre[1]) * c0[j] + sig(pre[0]) * std::tanh(pre[2]);
    EXPECT_NEAR(cn[j], c, 1e-12);
    EXPECT_NEAR(out[j], sig(pre[3]) * std::tanh(c), 1e-12);
    EXPECT_NEAR(hn[j], out[j], 1e-15);
  }
}

// padding is never read; reverse on a row equals forward on the reversed row; hn at len.
TEST(Lstm, MaskingAndReverseSemantics) {
  const int B = 2, T = 4, C = 2, H = 3;
  V x = randn(B * T * C, 141), wih = randn(4 * H * C, 142), whh = randn(4 * H * H, 143), b = randn(4 * H, 144);
  std::vector<int32_t> lens = {4, 2};
  V out(B * T * H), hn(B * H), cn(B * H);
  LstmWork<double> wk;
  LstmDims rd{.B = B, .T = T, .C = C, .H = H, .reverse = true};
  lstm_forward(out.data(), hn.data(), cn.data(), wk, x.data(), lens.data(), nullptr, nullptr, wih.data(), whh.data(),
               b.data(), rd);
  // padding of row 1 changed: nothing changes
  V x2 = x;
  for (int t = 2; t < T; t++)
    for (int c = 0; c < C; c++) x2[(1 * T + t) * C + c] = 1e3;
  V out2(out.size()), hn2(hn.size()), cn2(cn.size());
  lstm_forward(out2.data(), hn2.data(), cn2.data(), wk, x2.data(), lens.data(), nullptr, nullptr, wih.data(),
               whh.data(), b.data(), rd);
  for (size_t i = 0; i < out.size(); i++) EXPECT_EQ(out[i], out2[i]);
  for (size_t i = 0; i < hn.size(); i++) EXPECT_EQ(hn[i], hn2[i]);
  for (int t = 2; t < T; t++)
    for (int j = 0; j < H; j++) EXPECT_EQ(out[(1 * T + t) * H + j], 0.0);
  // row 1 alone, reversed by hand, forward direction, length 2
  V xr(2 * C);
  for (int c = 0; c < C; c++) xr[c] = x[(1 * T + 1) * C + c], xr[C + c] = x[(1 * T + 0) * C + c];
  V o1(2 * H), h1(H), c1(H);
  LstmWork<double> wk1;
  lstm_forward(o1.data(), h1.data(), c1.data(), wk1, xr.data(), nullptr, nullptr, nullptr, wih.data(), whh.data(),
               b.data(), {.B = 1, .T = 2, .C = C, .H = H});
  for (int j = 0; j < H; j++) {
    EXPECT_NEAR(out[(1 * T + 1) * H + j], o1[j], 1e-12);  // first processed = last position
    EXPECT_NEAR(out[(1 * T + 0) * H + j], o1[H + j], 1e-12);
    EXPECT_NEAR(hn[1 * H + j], h1[j], 1e-12);
  }
  std::vector<int32_t> bad = {5, 1};
  EXPECT_THROW(lstm_forward(out.data(), hn.data(), cn.data(), wk, x.data(), bad.data(), nullptr, nullptr, wih.data(),
                            whh.data(), b.data(), rd),
               std::out_of_range);
}

TEST(Lstm, FloatMatchesDouble) {
  const int B = 3, T = 6, C = 5, H = 8;
  V x = randn(B * T * C, 151), wih = randn(4 * H * C, 152, 0.3), whh = randn(4 * H * H, 153, 0.3),
    b = randn(4 * H, 154, 0.3);
  std::vector<int32_t> lens = {6, 3, 1};
  auto f = [](const V& v) { return std::vector<float>(v.begin(), v.end()); };
  auto xf = f(x), wihf = f(wih), whhf = f(whh), bf = f(b);
  V out(B * T * H);
  std::vector<float> outf(B * T * H);
  LstmWork<double> wd;
  LstmWork<float> wf;
  LstmDims d{.B = B, .T = T, .C = C, .H = H};
  lstm_forward<double>(out.data(), nullptr, nullptr, wd, x.data(), lens.data(), nullptr, nullptr, wih.data(),
                       whh.data(), b.data(), d);
  lstm_forward<float>(outf.data(), nullptr, nullptr, wf, xf.data(), lens.data(), nullptr, nullptr, wihf.data(),
                      whhf.data(), bf.data(), d);
  for (size_t i = 0; i < out.size(); i++) EXPECT_NEAR(outf[i], out[i], 1e-5);
}

// more rows than one kernel call (8 + 2 + 1) and units past one packed panel, partly padded
TEST(Lstm, GradientsAcrossPanelsAndRowBlocks) {
  check_lstm({{.B = 11, .T = 4, .C = 2, .H = 20}, {4, 3, 4, 1, 2, 4, 4, 3, 0, 4, 2}, true}, 161);
}

// no step to run (T = 0, or every row of length 0): the final state is the initial one and its
// gradient passes straight to h0/c0
TEST(Lstm, NoStepsPassTheStateThrough) {
  const int B = 2, C = 3, H = 5;
  V wih = randn(4 * H * C, 191), whh = randn(4 * H * H, 192), b = randn(4 * H, 193), h0 = randn(B * H, 194),
    c0 = randn(B * H, 195), rh = randn(B * H, 196), rc = randn(B * H, 197);
  for (int T : {0, 3}) {
    std::vector<int32_t> lens(B, 0);
    V x(size_t(B) * T * C, 1.0), out(size_t(B) * T * H, 7.0), hn(B * H), cn(B * H);
    LstmWork<double> wk;
    const LstmDims d{.B = B, .T = T, .C = C, .H = H};
    lstm_forward(out.data(), hn.data(), cn.data(), wk, x.data(), lens.data(), h0.data(), c0.data(), wih.data(),
                 whh.data(), b.data(), d);
    EXPECT_EQ(hn, h0) << "T=" << T;
    EXPECT_EQ(cn, c0) << "T=" << T;
    for (double v : out) EXPECT_EQ(v, 0.0);
    V dh0(B * H), dc0(B * H), dwhh(whh.size());
    lstm_backward(nullptr, dh0.data(), dc0.data(), nullptr, dwhh.data(), nullptr, wk, nullptr, rh.data(), rc.data(),
                  x.data(), lens.data(), wih.data(), whh.data(), d);
    EXPECT_EQ(dh0, rh) << "T=" << T;
    EXPECT_EQ(dc0, rc) << "T=" << T;
    for (double v : dwhh) EXPECT_EQ(v, 0.0);
  }
}

// the step loop on packed weights (T >= 2) against one-step calls chained through h0/c0 (the
// acting path: one GEMM per call)
TEST(Lstm, StepLoopMatchesChainedSingleSteps) {
  const int B = 5, T = 4, C = 3, H = 40;
  V x = randn(B * T * C, 171), wih = randn(4 * H * C, 172, 0.3), whh = randn(4 * H * H, 173, 0.3),
    b = randn(4 * H, 174, 0.3);
  V out(B * T * H);
  LstmWork<double> wk;
  lstm_forward<double>(out.data(), nullptr, nullptr, wk, x.data(), nullptr, nullptr, nullptr, wih.data(), whh.data(),
                       b.data(), {.B = B, .T = T, .C = C, .H = H});
  V h(B * H, 0.0), c(B * H, 0.0), xs(B * C), o(B * H), hn(B * H), cn(B * H);
  LstmWork<double> w1;
  for (int t = 0; t < T; t++) {
    for (int bb = 0; bb < B; bb++)
      for (int k = 0; k < C; k++) xs[bb * C + k] = x[(bb * T + t) * C + k];
    lstm_forward<double>(o.data(), hn.data(), cn.data(), w1, xs.data(), nullptr, h.data(), c.data(), wih.data(),
                         whh.data(), b.data(), {.B = B, .T = 1, .C = C, .H = H});
    h = hn, c = cn;
    for (int bb = 0; bb < B; bb++)
      for (int j = 0; j < H; j++) EXPECT_NEAR(out[(bb * T + t) * H + j], o[bb * H + j], 1e-12);
  }
}

// the step loop split over 2 threads by hidden units agrees with one thread (up to the rounding of
// the GEMMs around it, which split by threads too)
TEST(Lstm, TwoThreadsAgreeWithOne) {
  const int B = 11, T = 6, C = 5, H = 72;  // 11 x 288 x 72 multiply-adds a step: the parallel path
  std::vector<int32_t> lens = {6, 2, 6, 5, 0, 6, 1, 3, 6, 4, 6};
  auto f = [](const V& v) { return std::vector<float>(v.begin(), v.end()); };
  const auto x = f(randn(B * T * C, 181)), wih = f(randn(4 * H * C, 182, 0.2)), whh = f(randn(4 * H * H, 183, 0.2)),
             b = f(randn(4 * H, 184, 0.2)), r = f(randn(B * T * H, 185)), rh = f(randn(B * H, 186));
  struct Out {
    std::vector<float> out, hn, dx, dwih, dwhh, db;
  };
  auto run = [&](int threads) {
    set_threads(threads);
    Out o{std::vector<float>(B * T * H),  std::vector<float>(B * H),      std::vector<float>(x.size()),
          std::vector<float>(wih.size()), std::vector<float>(whh.size()), std::vector<float>(b.size())};
    LstmWork<float> wk;
    const LstmDims d{.B = B, .T = T, .C = C, .H = H, .reverse = true};
    lstm_forward<float>(o.out.data(), o.hn.data(), nullptr, wk, x.data(), lens.data(), nullptr, nullptr, wih.data(),
                        whh.data(), b.data(), d);
    lstm_backward<float>(o.dx.data(), nullptr, nullptr, o.dwih.data(), o.dwhh.data(), o.db.data(), wk, r.data(),
                         rh.data(), nullptr, x.data(), lens.data(), wih.data(), whh.data(), d);
    set_threads(0);
    return o;
  };
  const Out one = run(1), two = run(2);
  auto expect_close = [](const char* what, const std::vector<float>& a, const std::vector<float>& b) {
    float scale = 0, err = 0;
    for (size_t i = 0; i < a.size(); i++) {
      scale = std::max(scale, std::abs(a[i]));
      err = std::max(err, std::abs(a[i] - b[i]));
    }
    EXPECT_GT(scale, 0.0f) << what;
    EXPECT_LE(err, 1e-5f * scale) << what << ": 1 thread vs 2 differ by " << err << " at scale " << scale;
  };
  expect_close("out", one.out, two.out);
  expect_close("hn", one.hn, two.hn);
  expect_close("dx", one.dx, two.dx);
  expect_close("dw_ih", one.dwih, two.dwih);
  expect_close("dw_hh", one.dwhh, two.dwhh);
  expect_close("db", one.db, two.db);
}

// ------------------------------------------------------------------ gaussian
TEST(Gaussian, ParamsSampleKlGradients) {
  const int B = 3, D = 4;
  V raw = randn(B * 2 * D, 161), eps = randn(B * D, 162), r = randn(B * D, 163);
  V mu(B * D), sg(B * D), z(B * D);
  auto loss = [&] {
    gaussian_params_forward(mu.data(), sg.data(), raw.data(), B, D);
    gaussian_sample_forward(z.data(), mu.data(), sg.data(), eps.data(), z.size());
    return dot(z.data(), r.data(), z.size());
  };
  loss();
  for (double s : sg) EXPECT_GT(s, kSigmaMin);
  V dmu(B * D), dsg(B * D), draw(raw.size());
  gaussian_sample_backward(dmu.data(), dsg.data(), r.data(), eps.data(), z.size());
  gaussian_params_backward(draw.data(), dmu.data(), dsg.data(), raw.data(), B, D);
  fd_max_err("gaussian params+sample draw", raw.data(), draw.data(), raw.size(), loss);

  V mq = randn(B * D, 164), mp = randn(B * D, 165), sq(B * D), sp(B * D), kl(B), rk = randn(B, 166);
  for (int i = 0; i < B * D; i++) sq[i] = 0.3 + std::abs(mq[i]), sp[i] = 0.5 + 0.5 * std::abs(mp[i]);
  auto kloss = [&] {
    gaussian_kl_forward(kl.data(), mq.data(), sq.data(), mp.data(), sp.data(), B, D);
    return dot(kl.data(), rk.data(), B);
  };
  kloss();
  V dmq(B * D), dsq(B * D), dmp(B * D), dsp(B * D);
  gaussian_kl_backward(dmq.data(), dsq.data(), dmp.data(), dsp.data(), rk.data(), mq.data(), sq.data(), mp.data(),
                       sp.data(), B, D);
  fd_max_err("kl dmu_q", mq.data(), dmq.data(), mq.size(), kloss);
  fd_max_err("kl ds_q", sq.data(), dsq.data(), sq.size(), kloss);
  fd_max_err("kl dmu_p", mp.data(), dmp.data(), mp.size(), kloss);
  fd_max_err("kl ds_p", sp.data(), dsp.data(), sp.size(), kloss);
}

TEST(Gaussian, KlValues) {
  double m = 0.3, s = 0.7, k;
  gaussian_kl_forward(&k, &m, &s, &m, &s, 1, 1);
  EXPECT_NEAR(k, 0, 1e-15);
  // KL(N(1, 1) || N(0, 2^2)) = log 2 + (1 + 1) / 8 - 1/2
  double mq = 1, sq = 1, mp = 0, sp = 2;
  gaussian_kl_forward(&k, &mq, &sq, &mp, &sp, 1, 1);
  EXPECT_NEAR(k, std::log(2.0) + 2.0 / 8 - 0.5, 1e-15);
}

TEST(Gaussian, SampleMomentsWithRng) {
  const size_t N = 200000;
  std::vector<double> eps(N), mu(N, 1.5), sg(N, 0.5), z(N);
  Rng rng(3);
  rng.fill_normal(eps.data(), N);
  gaussian_sample_forward(z.data(), mu.data(), sg.data(), eps.data(), N);
  double m = std::accumulate(z.begin(), z.end(), 0.0) / N, v = 0;
  for (double x : z) v += (x - m) * (x - m);
  v /= N;
  EXPECT_NEAR(m, 1.5, 0.01);
  EXPECT_NEAR(std::sqrt(v), 0.5, 0.01);
}

// ------------------------------------------------------------------ logistic mixture
TEST(LogisticMixture, GradientsIncludingEdgeBins) {
  const int B = 3, A = 4, K = 3, NB = 256;
  V P = randn(B * A * 3 * K, 171);
  // means in [-1,1], log-scales in [-4,-1] (away from the -7 clamp)
  for (int r = 0; r < B * A; r++)
    for (int k = 0; k < K; k++) {
      P[r * 3 * K + K + k] = std::tanh(P[r * 3 * K + K + k]);
      P[r * 3 * K + 2 * K + k] = -2.5 + std::tanh(P[r * 3 * K + 2 * K + k]) * 1.5;
    }
  std::vector<int32_t> target = {0, 255, 128, 3, 200, 0, 255, 17, 64, 250, 1, 254};
  V lp(B * A), r = randn(B * A, 172);
  auto loss = [&] {
    logistic_mixture_forward(lp.data(), P.data(), target.data(), B, A, K, NB);
    return dot(lp.data(), r.data(), lp.size());
  };
  loss();
  V dP(P.size());
  logistic_mixture_backward(dP.data(), r.data(), P.data(), target.data(), B, A, K, NB);
  fd_max_err("mixture dparams", P.data(), dP.data(), P.size(), loss);
}

TEST(LogisticMixture, TinyMassBranchAndClampGradients) {
  // a narrow component far from the target exercises the density branch; a log-scale below
  // the clamp gets zero gradient.
  const int K = 2, NB = 256;
  V P = {0.3, -0.2, /*means*/ 0.9, -0.5, /*log-scales*/ -5.0, -8.0};
  std::vector<int32_t> target = {100};
  double lp, g = 1.0;
  auto loss = [&] {
    logistic_mixture_forward(&lp, P.data(), target.data(), 1, 1, K, NB);
    return lp;
  };
  loss();
  V dP(P.size());
  logistic_mixture_backward(dP.data(), &g, P.data(), target.data(), 1, 1, K, NB);
  EXPECT_EQ(dP[5], 0.0);
  fd_max_err("mixture tiny-mass", P.data(), dP.data(), 5, loss);  // all but the clamped entry
}

TEST(LogisticMixture, LogScaleFloorIsAParameter) {
  // with ls_min = -4 a log-scale of -6 acts as -4 (same loss, zero gradient), one of -3 is free
  // and finite-difference checked; sampling and the mode see the same floor.
  const int K = 2, NB = 256;
  V P = {0.1, -0.4, /*means*/ 0.2, -0.3, /*log-scales*/ -6.0, -3.0};
  V Q = P;
  Q[4] = -4.0;
  std::vector<int32_t> target = {140};
  double lp, lq, g = 1.0;
  logistic_mixture_forward(&lq, Q.data(), target.data(), 1, 1, K, NB, -4.0);
  auto loss = [&] {
    logistic_mixture_forward(&lp, P.data(), target.data(), 1, 1, K, NB, -4.0);
    return lp;
  };
  loss();
  EXPECT_DOUBLE_EQ(lp, lq);
  double l7;
  logistic_mixture_forward(&l7, P.data(), target.data(), 1, 1, K, NB);  // default floor -7
  EXPECT_NE(l7, lp);
  V dP(P.size());
  logistic_mixture_backward(dP.data(), &g, P.data(), target.data(), 1, 1, K, NB, -4.0);
  EXPECT_EQ(dP[4], 0.0);
  EXPECT_NE(dP[5], 0.0);
  fd_max_err("mixture floor -4", P.data(), dP.data(), 4, loss);  // logits and means
  fd_max_err("mixture floor -4 free log-scale", P.data() + 5, dP.data() + 5, 1, loss);
  // one component at the floor: the mode is its mean's bin whatever the raw log-scale below
  V W = {0.0, /*mean*/ 0.5, /*log-scale*/ -9.0};
  int32_t m4, m4b;
  logistic_mixture_mode(&m4, W.data(), 1, 1, 1, NB, -4.0);
  W[2] = -4.0;
  logistic_mixture_mode(&m4b, W.data(), 1, 1, 1, NB, -4.0);
  EXPECT_EQ(m4, m4b);
  EXPECT_EQ(m4, value_to_bin(0.5, NB));
}

TEST(LogisticMixture, ProbabilitiesSumToOneOverBins) {
  const int K = 3, NB = 256;
  for (double ls : {-1.0, -3.0, -4.5}) {
    V P = {0.5, -1.0, 0.2, -0.6, 0.1, 0.95, ls, ls + 0.5, ls - 0.3};
    double total = 0;
    for (int i = 0; i < NB; i++) {
      int32_t t = i;
      double lp;
      logistic_mixture_forward(&lp, P.data(), &t, 1, 1, K, NB);
      total += std::exp(lp);
    }
    // exact when every bin's mass is above 1e-5; the density approximation for the others
    // (as PixelCNN++) perturbs the sum slightly.
    EXPECT_NEAR(total, 1.0, 1e-4) << "log-scale " << ls;
  }
}

TEST(LogisticMixture, ModeAndSampling) {
  const int K = 2, NB = 256, A = 2;
  // dim 0: one dominant component at 0.5; dim 1: a component at -1 edge dominates
  V P = {3.0, -3.0, 0.5, -0.5, -3.0, -3.0, /**/ 2.0, -2.0, -1.2, 0.4, -2.0, -2.0};
  int32_t mode[2];
  logistic_mixture_mode(mode, P.data(), 1, A, K, NB);
  EXPECT_EQ(mode[0], value_to_bin(0.5, NB));
  EXPECT_EQ(mode[1], 0);  // mass beyond -1 piles into the edge bin
  // a wide component: the edge bins hold the most discretized mass (its tails) but the mode is
  // the bin with the most mass over its own width, at the component's mean
  {
    V W = {0.0, 0.3, std::log(0.6)};
    int32_t m1;
    logistic_mixture_mode(&m1, W.data(), 1, 1, 1, NB);
    EXPECT_NEAR(m1, value_to_bin(0.3, NB), 1);
    double l_edge, l_mode;
    int32_t edge = NB - 1;
    logistic_mixture_forward(&l_edge, W.data(), &edge, 1, 1, 1, NB);
    logistic_mixture_forward(&l_mode, W.data(), &m1, 1, 1, 1, NB);
    EXPECT_GT(l_edge, l_mode) << "the case where the discretized argmax would pick the edge";
  }
  // for narrow components the mode agrees with the argmax of the forward over all bins, in float too
  {
    std::vector<float> Pf(P.begin(), P.end());
    for (int a = 0; a < A; a++) {
      int best = -1;
      double best_lp = -1e300;
      for (int i = 0; i < NB; i++) {
        int32_t t[2] = {i, i};
        double l2[2];
        float lf[2];
        logistic_mixture_forward(l2, P.data(), t, 1, A, K, NB);
        logistic_mixture_forward(lf, Pf.data(), t, 1, A, K, NB);
        EXPECT_NEAR(lf[a], l2[a], 1e-4 * std::max(1.0, std::abs(l2[a])));
        if (l2[a] > best_lp) best_lp = l2[a], best = i;
      }
      EXPECT_EQ(best, mode[a]);
    }
  }
  // sampling frequency of dim 0's mode bin matches its probability
  Rng rng(5);
  const int N = 40000;
  int hits = 0;
  for (int n = 0; n < N; n++) {
    int32_t bins[2];
    logistic_mixture_sample(bins, P.data(), rng, 1, A, K, NB);
    ASSERT_GE(bins[0], 0);
    ASSERT_LT(bins[1], NB);
    hits += bins[0] == mode[0];
  }
  int32_t t[2] = {mode[0], 0};
  double lp[2];
  logistic_mixture_forward(lp, P.data(), t, 1, A, K, NB);
  const double p = std::exp(lp[0]);
  EXPECT_NEAR(double(hits) / N, p, 4 * std::sqrt(p * (1 - p) / N) + 1e-3);
  EXPECT_EQ(value_to_bin(bin_center(77, NB), NB), 77);
  EXPECT_EQ(value_to_bin(-5, NB), 0);
  EXPECT_EQ(value_to_bin(5, NB), NB - 1);
  int32_t badt[2] = {256, 0};
  EXPECT_THROW(logistic_mixture_forward(lp, P.data(), badt, 1, A, K, NB), std::out_of_range);
}

}  // namespace
}  // namespace mcil::nn
