#include "nn/layers.h"

#include <omp.h>

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "nn/flops.h"
#include "nn/parallel.h"

namespace mcil::nn {

namespace {
template <class F>
using Mat = Eigen::Matrix<F, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <class F>
using RowVec = Eigen::Matrix<F, 1, Eigen::Dynamic>;
template <class F>
using MapM = Eigen::Map<Mat<F>>;
template <class F>
using CMapM = Eigen::Map<const Mat<F>>;
template <class F>
using MapV = Eigen::Map<RowVec<F>>;
template <class F>
using CMapV = Eigen::Map<const RowVec<F>>;
template <class F>
using ArrMap = Eigen::Map<Eigen::Array<F, Eigen::Dynamic, 1>>;
template <class F>
using CArrMap = Eigen::Map<const Eigen::Array<F, Eigen::Dynamic, 1>>;

// elementwise loops go parallel only when the work pays for waking threads.
constexpr size_t kParN = 1 << 15;

template <class F>
inline F sigm(F x) {
  // stable for large |x|
  if (x >= 0) return F(1) / (F(1) + std::exp(-x));
  F e = std::exp(x);
  return e / (F(1) + e);
}
template <class F>
inline F softplus(F x) {
  return x > 0 ? x + std::log1p(std::exp(-x)) : std::log1p(std::exp(x));
}

// C = A B (Acc: C += A B) as single-threaded Eigen GEMMs, split over the OpenMP threads by rows
// of C (by columns when C is wider than tall). Eigen's own parallel GEMM heap-allocates its
// packed blocks in every call; single-threaded GEMMs pack on the stack (EIGEN_STACK_ALLOCATION_
// LIMIT in nn/CMakeLists.txt), so that a training step allocates nothing. Below kParGemm
// multiply-adds one thread does it all (Eigen's own threshold is 2 x 50000).
constexpr double kParGemm = 1e5;
std::atomic<uint64_t> g_gemm_flops{0};
template <bool Acc, class CM, class AM, class BM>
void gemm(CM C, const AM& A, const BM& Bm) {
  auto part = [](auto&& c, const auto& a, const auto& b) {
    if constexpr (Acc)
      c.noalias() += a * b;
    else
      c.noalias() = a * b;
  };
  const Eigen::Index R = C.rows(), Cc = C.cols(), K = A.cols();
  if (R == 0 || Cc == 0) return;
  g_gemm_flops.fetch_add(2 * uint64_t(R) * uint64_t(Cc) * uint64_t(K), std::memory_order_relaxed);
  if (!go_parallel(double(R) * double(Cc) * double(K) >= kParGemm)) {
    part(C, A, Bm);
    return;
  }
#pragma omp parallel
  {
    const Eigen::Index t = omp_get_thread_num(), n = omp_get_num_threads();
    if (R >= Cc) {
      const Eigen::Index r0 = R * t / n, r1 = R * (t + 1) / n;
      if (r1 > r0) part(C.middleRows(r0, r1 - r0), A.middleRows(r0, r1 - r0), Bm);
    } else {
      const Eigen::Index c0 = Cc * t / n, c1 = Cc * (t + 1) / n;
      if (c1 > c0) part(C.middleCols(c0, c1 - c0), A, Bm.middleCols(c0, c1 - c0));
    }
  }
}
}  // namespace

uint64_t gemm_flops() { return g_gemm_flops.load(std::memory_order_relaxed); }

// ============================================================================= linear
template <class F>
void linear_forward(F* out, const F* inp, const F* w, nd<const F*> b, int B, int C, int OC) {
  MapM<F> O(out, B, OC);
  CMapM<F> X(inp, B, C), W(w, OC, C);
  if (b) {
    O.rowwise() = CMapV<F>(b, OC);  // bias first, then the GEMM accumulates: no temporary
    gemm<true>(O, X, W.transpose());
  } else {
    gemm<false>(O, X, W.transpose());
  }
}

template <class F>
void linear_backward(nd<F*> dinp, nd<F*> dw, nd<F*> db, const F* dout, const F* inp, const F* w, int B, int C, int OC) {
  CMapM<F> D(dout, B, OC);
  if (dinp) gemm<true>(MapM<F>(dinp, B, C), D, CMapM<F>(w, OC, C));
  if (dw) gemm<true>(MapM<F>(dw, OC, C), D.transpose(), CMapM<F>(inp, B, C));
  if (db) {  // row by row: contiguous, vectorised, no temporary
    MapV<F> dbv(db, OC);
    for (int r = 0; r < B; r++) dbv += D.row(r);
  }
}

// ============================================================================= activations
template <class F>
void relu_forward(F* out, const F* inp, size_t N) {
  parallel_for(N > kParN, N, [&](size_t i) { out[i] = inp[i] > F(0) ? inp[i] : F(0); });
}
template <class F>
void relu_backward(F* dinp, const F* out, const F* dout, size_t N) {
  parallel_for(N > kParN, N, [&](size_t i) { dinp[i] += out[i] > F(0) ? dout[i] : F(0); });
}
template <class F>
void tanh_forward(F* out, const F* inp, size_t N) {
  parallel_for(N > kParN, N, [&](size_t i) { out[i] = std::tanh(inp[i]); });
}
template <class F>
void tanh_backward(F* dinp, const F* out, const F* dout, size_t N) {
  parallel_for(N > kParN, N, [&](size_t i) { dinp[i] += (F(1) - out[i] * out[i]) * dout[i]; });
}
template <class F>
void sigmoid_forward(F* out, const F* inp, size_t N) {
  parallel_for(N > kParN, N, [&](size_t i) { out[i] = sigm(inp[i]); });
}
template <class F>
void sigmoid_backward(F* dinp, const F* out, const F* dout, size_t N) {
  parallel_for(N > kParN, N, [&](size_t i) { dinp[i] += out[i] * (F(1) - out[i]) * dout[i]; });
}
template <class F>
void softplus_forward(F* out, const F* inp, size_t N) {
  parallel_for(N > kParN, N, [&](size_t i) { out[i] = softplus(inp[i]); });
}
template <class F>
void softplus_backward(F* dinp, const F* inp, const F* dout, size_t N) {
  parallel_for(N > kParN, N, [&](size_t i) { dinp[i] += sigm(inp[i]) * dout[i]; });
}

// ============================================================================= concat
namespace {
template <class Blk>
int concat_width(const Blk* blocks, int n, int B) {
  int W = 0;
  for (int j = 0; j < n; j++) {
    if (blocks[j].repeat < 1 || B % blocks[j].repeat != 0)
      throw std::invalid_argument("concat: block " + std::to_string(j) + " repeat " + std::to_string(blocks[j].repeat) +
                                  " does not divide rows " + std::to_string(B));
    W += blocks[j].width;
  }
  return W;
}
}  // namespace

template <class F>
void concat_forward(F* out, const Cols<F>* blocks, int n, int B) {
  const int W = concat_width(blocks, n, B);
  parallel_for(size_t(B) * W > kParN, B, [&](int r) {
    F* o = out + size_t(r) * W;
    for (int j = 0; j < n; j++) {
      const auto& k = blocks[j];
      std::memcpy(o, k.x + size_t(r / k.repeat) * k.width, sizeof(F) * k.width);
      o += k.width;
    }
  });
}

template <class F>
void concat_backward(const DCols<F>* blocks, int n, const F* dout, int B) {
  const int W = concat_width(blocks, n, B);
  int off = 0;
  for (int j = 0; j < n; j++) {
    const auto& k = blocks[j];
    if (k.dx) {
      const int rows = B / k.repeat;
      // one input row per iteration: repeated output rows sum into it without races.
      parallel_for(size_t(B) * k.width > kParN, rows, [&](int ri) {
        F* d = k.dx + size_t(ri) * k.width;
        for (int r = ri * k.repeat; r < (ri + 1) * k.repeat; r++) {
          const F* g = dout + size_t(r) * W + off;
          for (int c = 0; c < k.width; c++) d[c] += g[c];
        }
      });
    }
    off += k.width;
  }
}

// ============================================================================= conv2d (NHWC)
namespace {
void check_conv(const Conv2dShape& s) {
  if (s.B < 0 || s.H <= 0 || s.W <= 0 || s.C <= 0 || s.OC <= 0 || s.KH <= 0 || s.KW <= 0 || s.stride <= 0 ||
      s.pad < 0 || s.OH() <= 0 || s.OW() <= 0)
    throw std::invalid_argument(
        "conv2d: bad shape B=" + std::to_string(s.B) + " H=" + std::to_string(s.H) + " W=" + std::to_string(s.W) +
        " C=" + std::to_string(s.C) + " OC=" + std::to_string(s.OC) + " K=" + std::to_string(s.KH) + "x" +
        std::to_string(s.KW) + " stride=" + std::to_string(s.stride) + " pad=" + std::to_string(s.pad));
}
}  // namespace

namespace {
// target im2col block: about 256 KB of floats per thread (L2), at least one image.
constexpr size_t kConvBlockFloats = size_t(1) << 16;

template <class F, class In>
inline void copy_scaled(F* dst, const In* src, int n, F scale) {
  if constexpr (std::is_same_v<F, In>) {
    (void)scale;
    std::memcpy(dst, src, sizeof(F) * n);
  } else {
    for (int i = 0; i < n; i++) dst[i] = F(src[i]) * scale;
  }
}

// im2col of images b0 .. b0+nb-1 into col [nb*OH*OW, KH*KW*C]: row (b,oh,ow), columns
// (kh,kw,c); each (kh,kw) is one contiguous copy of C channels, a whole patch row of KW*C
// values at once when it lies inside the image.
template <class F, class In>
void im2col_block(F* col, const In* inp, F scale, const Conv2dShape& s, int b0, int nb) {
  const int OH = s.OH(), OW = s.OW(), C = s.C;
  F* dst = col;
  for (int bb = b0; bb < b0 + nb; bb++)
    for (int oh = 0; oh < OH; oh++)
      for (int ow = 0; ow < OW; ow++) {
        const int iw0 = ow * s.stride - s.pad;
        const bool cols_inside = iw0 >= 0 && iw0 + s.KW <= s.W;
        for (int kh = 0; kh < s.KH; kh++) {
          const int ih = oh * s.stride - s.pad + kh;
          if (cols_inside && ih >= 0 && ih < s.H) {
            copy_scaled(dst, inp + ((size_t(bb) * s.H + ih) * s.W + iw0) * C, s.KW * C, scale);
            dst += s.KW * C;
            continue;
          }
          for (int kw = 0; kw < s.KW; kw++, dst += C) {
            const int iw = iw0 + kw;
            if (ih < 0 || ih >= s.H || iw < 0 || iw >= s.W)
              std::fill(dst, dst + C, F(0));
            else
              copy_scaled(dst, inp + ((size_t(bb) * s.H + ih) * s.W + iw) * C, C, scale);
          }
        }
      }
}

// col2im: adds dcol [nb*OH*OW, KH*KW*C] onto dinp images b0 .. b0+nb-1.
template <class F>
void col2im_block(F* dinp, const F* dcol, const Conv2dShape& s, int b0, int nb) {
  const int OH = s.OH(), OW = s.OW(), C = s.C;
  const F* src = dcol;
  for (int bb = b0; bb < b0 + nb; bb++)
    for (int oh = 0; oh < OH; oh++)
      for (int ow = 0; ow < OW; ow++) {
        const int iw0 = ow * s.stride - s.pad;
        const bool cols_inside = iw0 >= 0 && iw0 + s.KW <= s.W;
        for (int kh = 0; kh < s.KH; kh++) {
          const int ih = oh * s.stride - s.pad + kh;
          if (cols_inside && ih >= 0 && ih < s.H) {  // contiguous KW*C run
            F* d = dinp + ((size_t(bb) * s.H + ih) * s.W + iw0) * C;
            for (int c = 0; c < s.KW * C; c++) d[c] += src[c];
            src += s.KW * C;
            continue;
          }
          for (int kw = 0; kw < s.KW; kw++, src += C) {
            const int iw = iw0 + kw;
            if (ih < 0 || ih >= s.H || iw < 0 || iw >= s.W) continue;
            F* d = dinp + ((size_t(bb) * s.H + ih) * s.W + iw) * C;
            for (int c = 0; c < C; c++) d[c] += src[c];
          }
        }
      }
}

template <class F, class In>
void conv_forward_impl(F* out, Conv2dWork<F>& work, const In* inp, F scale, const F* w, const F* b,
                       const Conv2dShape& s) {
  check_conv(s);
  work.resize(s);
  const int P = s.OH() * s.OW(), KK = s.KH * s.KW * s.C;
  const int g = Conv2dWork<F>::block(s), nblk = (s.B + g - 1) / g;
  CMapM<F> Wm(w, s.OC, KK);
  auto run = [&](int blk, F* col) {
    const int b0 = blk * g, nb = std::min(g, s.B - b0), rows = nb * P;
    im2col_block(col, inp, scale, s, b0, nb);
    MapM<F> O(out + size_t(b0) * P * s.OC, rows, s.OC);
    CMapM<F> X(col, rows, KK);
    if (b) {
      O.rowwise() = CMapV<F>(b, s.OC);
      gemm<true>(O, X, Wm.transpose());
    } else {
      gemm<false>(O, X, Wm.transpose());
    }
  };
  if (go_parallel(nblk > 1)) {
#pragma omp parallel num_threads(work.threads)
    {
      F* col = work.col.data() + size_t(omp_get_thread_num()) * work.col_n;
#pragma omp for schedule(static)
      for (int blk = 0; blk < nblk; blk++) run(blk, col);
    }
  } else {
    for (int blk = 0; blk < nblk; blk++) run(blk, work.col.data());
  }
}

template <class F, class In>
void conv_backward_impl(F* dinp, F* dw, F* db, Conv2dWork<F>& work, const F* dout, const In* inp, F scale, const F* w,
                        const Conv2dShape& s) {
  check_conv(s);
  if (!dinp && !dw && !db) return;
  work.resize(s);
  const int P = s.OH() * s.OW(), KK = s.KH * s.KW * s.C, OC = s.OC;
  const int g = Conv2dWork<F>::block(s), nblk = (s.B + g - 1) / g;
  const size_t wn = size_t(OC) * KK;
  // thread t: its im2col/dcol scratch and its dW/db partial
  auto zero_partial = [&](int t) {
    if (dw || db) std::fill_n(work.dwb.data() + size_t(t) * work.grad_n, wn + OC, F(0));
  };
  auto run = [&](int blk, int t) {
    F* col = work.col.data() + size_t(t) * work.col_n;
    F* dcol = work.dcol.data() + size_t(t) * work.col_n;
    F* gw = work.dwb.data() + size_t(t) * work.grad_n;
    const int b0 = blk * g, nb = std::min(g, s.B - b0), rows = nb * P;
    CMapM<F> D(dout + size_t(b0) * P * OC, rows, OC);
    if (dw) {
      im2col_block(col, inp, scale, s, b0, nb);
      gemm<true>(MapM<F>(gw, OC, KK), D.transpose(), CMapM<F>(col, rows, KK));
    }
    if (db) {
      MapV<F> GB(gw + wn, OC);
      for (int r = 0; r < rows; r++) GB += D.row(r);
    }
    if (dinp) {
      gemm<false>(MapM<F>(dcol, rows, KK), D, CMapM<F>(w, OC, KK));
      col2im_block(dinp, dcol, s, b0, nb);
    }
  };
  int used = 1;
  if (go_parallel(nblk > 1)) {
#pragma omp parallel num_threads(work.threads)
    {
      const int t = omp_get_thread_num();
#pragma omp single
      used = omp_get_num_threads();
      zero_partial(t);
#pragma omp for schedule(static)
      for (int blk = 0; blk < nblk; blk++) run(blk, t);
    }
  } else {
    zero_partial(0);
    for (int blk = 0; blk < nblk; blk++) run(blk, 0);
  }
  // partials summed in thread order: the same result for the same thread count
  for (int t = 0; t < used; t++) {
    const F* gw = work.dwb.data() + size_t(t) * work.grad_n;
    if (dw) ArrMap<F>(dw, wn) += CArrMap<F>(gw, wn);
    if (db) ArrMap<F>(db, OC) += CArrMap<F>(gw + wn, OC);
  }
}
}  // namespace

template <class F>
int Conv2dWork<F>::block(const Conv2dShape& s) {
  const size_t per_image = size_t(s.OH()) * s.OW() * s.KH * s.KW * s.C;
  const size_t g = std::max<size_t>(1, kConvBlockFloats / std::max<size_t>(1, per_image));
  return int(std::min<size_t>(g, size_t(std::max(1, s.B))));
}

template <class F>
void Conv2dWork<F>::resize(const Conv2dShape& s) {
  const int nt = std::max(1, omp_get_max_threads());
  const size_t cn = size_t(block(s)) * s.OH() * s.OW() * s.KH * s.KW * s.C;
  const size_t gn = s.weight_size() + s.OC;
  if (nt <= threads && cn <= col_n && gn <= grad_n) return;
  threads = std::max(threads, nt);
  col_n = std::max(col_n, cn);
  grad_n = std::max(grad_n, gn);
  col.resize(size_t(threads) * col_n);
  dcol.resize(size_t(threads) * col_n);
  dwb.resize(size_t(threads) * grad_n);
}

template <class F>
void conv2d_forward(F* out, Conv2dWork<F>& work, const F* inp, const F* w, nd<const F*> b, const Conv2dShape& s) {
  conv_forward_impl<F, F>(out, work, inp, F(1), w, b, s);
}
template <class F>
void conv2d_forward_u8(F* out, Conv2dWork<F>& work, const uint8_t* inp, nd<F> scale, const F* w, nd<const F*> b,
                       const Conv2dShape& s) {
  conv_forward_impl<F, uint8_t>(out, work, inp, scale, w, b, s);
}
template <class F>
void conv2d_backward(nd<F*> dinp, nd<F*> dw, nd<F*> db, Conv2dWork<F>& work, const F* dout, const F* inp, const F* w,
                     const Conv2dShape& s) {
  conv_backward_impl<F, F>(dinp, dw, db, work, dout, inp, F(1), w, s);
}
template <class F>
void conv2d_backward_u8(nd<F*> dw, nd<F*> db, Conv2dWork<F>& work, const F* dout, const uint8_t* inp, nd<F> scale,
                        const Conv2dShape& s) {
  conv_backward_impl<F, uint8_t>(nullptr, dw, db, work, dout, inp, scale, nullptr, s);
}

// ============================================================================= spatial softmax
namespace {
template <class F>
inline F coord(int i, int n) {
  return n > 1 ? F(-1) + F(2) * F(i) / F(n - 1) : F(0);
}
}  // namespace

// channels are processed in chunks of kSsmChunk with the channel as the inner (contiguous,
// vectorised) loop; per-chunk accumulators live on the stack.
constexpr int kSsmChunk = 64;

template <class F>
void spatial_softmax_forward(F* out, F* probs, const F* inp, int B, int H, int W, int C) {
  const int HW = H * W;
  parallel_for(size_t(B) * HW * C > kParN, B, [&](int b) {
    const F* x = inp + size_t(b) * HW * C;
    F* p = probs + size_t(b) * HW * C;
    for (int c0 = 0; c0 < C; c0 += kSsmChunk) {
      const int n = std::min(kSsmChunk, C - c0);
      F m[kSsmChunk], sum[kSsmChunk], ex[kSsmChunk], ey[kSsmChunk];
      for (int c = 0; c < n; c++) m[c] = x[c0 + c], sum[c] = 0, ex[c] = 0, ey[c] = 0;
      for (int i = 1; i < HW; i++) {
        const F* xi = x + size_t(i) * C + c0;
        for (int c = 0; c < n; c++) m[c] = std::max(m[c], xi[c]);
      }
      for (int i = 0; i < HW; i++) {
        const F* xi = x + size_t(i) * C + c0;
        F* pi = p + size_t(i) * C + c0;
        for (int c = 0; c < n; c++) {
          pi[c] = std::exp(xi[c] - m[c]);
          sum[c] += pi[c];
        }
      }
      for (int c = 0; c < n; c++) sum[c] = F(1) / sum[c];
      for (int h = 0; h < H; h++) {
        const F cy = coord<F>(h, H);
        for (int w = 0; w < W; w++) {
          const F cx = coord<F>(w, W);
          F* pi = p + size_t(h * W + w) * C + c0;
          for (int c = 0; c < n; c++) {
            pi[c] *= sum[c];
            ex[c] += pi[c] * cx;
            ey[c] += pi[c] * cy;
          }
        }
      }
      F* o = out + size_t(b) * 2 * C + 2 * c0;
      for (int c = 0; c < n; c++) o[2 * c] = ex[c], o[2 * c + 1] = ey[c];
    }
  });
}

template <class F>
void spatial_softmax_backward(F* dinp, const F* dout, const F* probs, int B, int H, int W, int C) {
  const int HW = H * W;
  parallel_for(size_t(B) * HW * C > kParN, B, [&](int b) {
    const F* p = probs + size_t(b) * HW * C;
    F* dx = dinp + size_t(b) * HW * C;
    for (int c0 = 0; c0 < C; c0 += kSsmChunk) {
      const int n = std::min(kSsmChunk, C - c0);
      F ex[kSsmChunk], ey[kSsmChunk], gx[kSsmChunk], gy[kSsmChunk];
      const F* g = dout + size_t(b) * 2 * C + 2 * c0;
      for (int c = 0; c < n; c++) ex[c] = 0, ey[c] = 0, gx[c] = g[2 * c], gy[c] = g[2 * c + 1];
      for (int h = 0; h < H; h++) {
        const F cy = coord<F>(h, H);
        for (int w = 0; w < W; w++) {
          const F cx = coord<F>(w, W);
          const F* pi = p + size_t(h * W + w) * C + c0;
          for (int c = 0; c < n; c++) {
            ex[c] += pi[c] * cx;
            ey[c] += pi[c] * cy;
          }
        }
      }
      // d E[x] / d logit_i = p_i (x_i - E[x])
      for (int h = 0; h < H; h++) {
        const F cy = coord<F>(h, H);
        for (int w = 0; w < W; w++) {
          const F cx = coord<F>(w, W);
          const size_t i = size_t(h * W + w) * C + c0;
          for (int c = 0; c < n; c++) dx[i + c] += p[i + c] * (gx[c] * (cx - ex[c]) + gy[c] * (cy - ey[c]));
        }
      }
    }
  });
}

// ============================================================================= embedding mean
namespace {
void check_tokens(const int32_t* tokens, const int32_t* lens, int B, int L, int V) {
  for (int b = 0; b < B; b++) {
    if (lens[b] < 0 || lens[b] > L)
      throw std::out_of_range("embedding_mean: row " + std::to_string(b) + " has length " + std::to_string(lens[b]) +
                              ", outside [0," + std::to_string(L) + "]");
    for (int l = 0; l < lens[b]; l++) {
      int32_t t = tokens[size_t(b) * L + l];
      if (t < 0 || t >= V)
        throw std::out_of_range("embedding_mean: token " + std::to_string(t) + " at row " + std::to_string(b) +
                                " position " + std::to_string(l) + " is outside the vocabulary [0," +
                                std::to_string(V) + ")");
    }
  }
}
}  // namespace

template <class F>
void embedding_mean_forward(F* out, const int32_t* tokens, const int32_t* lens, const F* table, int B, int L, int V,
                            int E) {
  check_tokens(tokens, lens, B, L, V);
  for (int b = 0; b < B; b++) {
    F* o = out + size_t(b) * E;
    std::fill(o, o + E, F(0));
    const int n = lens[b];
    for (int l = 0; l < n; l++) {
      const F* row = table + size_t(tokens[size_t(b) * L + l]) * E;
      for (int e = 0; e < E; e++) o[e] += row[e];
    }
    if (n > 0) {
      const F inv = F(1) / F(n);
      for (int e = 0; e < E; e++) o[e] *= inv;
    }
  }
}

template <class F>
void embedding_mean_backward(F* dtable, const F* dout, const int32_t* tokens, const int32_t* lens, int B, int L, int V,
                             int E) {
  check_tokens(tokens, lens, B, L, V);
  // serial: rows share table entries, and the work is tiny.
  for (int b = 0; b < B; b++) {
    const int n = lens[b];
    if (n == 0) continue;
    const F inv = F(1) / F(n);
    const F* g = dout + size_t(b) * E;
    for (int l = 0; l < n; l++) {
      F* d = dtable + size_t(tokens[size_t(b) * L + l]) * E;
      for (int e = 0; e < E; e++) d[e] += g[e] * inv;
    }
  }
}

// ============================================================================= LSTM
template <class F>
void LstmWork<F>::resize(const LstmDims& dd) {
  d = dd;
  const size_t BT = size_t(dd.B) * dd.T, H = dd.H, C = dd.C;
  auto grow = [](auto& v, size_t n) {
    if (v.size() < n) v.resize(n);
  };
  grow(order, size_t(dd.B));
  grow(nact, size_t(dd.T));
  grow(off, size_t(dd.T) + 1);
  grow(count, size_t(dd.T) + 1);
  grow(xp, BT * C);
  grow(gates, BT * 4 * H);
  grow(h, BT * H);
  grow(c, BT * H);
  grow(tanh_c, BT * H);
  grow(h0s, size_t(dd.B) * H);
  grow(c0s, size_t(dd.B) * H);
  grow(dgates, BT * 4 * H);
  grow(hprev, BT * H);
  grow(dxp, BT * C);
  grow(dh, size_t(dd.B) * H);
  grow(dc, size_t(dd.B) * H);
  grow(wpack, size_t(4) * ((H + 63) / 64 * 64) * H);  // w_hh in panels, units padded to kPanel (32 or 16)
}

namespace {
void check_lstm(const LstmDims& d, const int32_t* lens) {
  if (d.B < 0 || d.T < 0 || d.C <= 0 || d.H <= 0)
    throw std::invalid_argument("lstm: bad dims B=" + std::to_string(d.B) + " T=" + std::to_string(d.T) +
                                " C=" + std::to_string(d.C) + " H=" + std::to_string(d.H));
  if (lens)
    for (int b = 0; b < d.B; b++)
      if (lens[b] < 0 || lens[b] > d.T)
        throw std::out_of_range("lstm: row " + std::to_string(b) + " has length " + std::to_string(lens[b]) +
                                ", outside [0," + std::to_string(d.T) + "]");
}
inline int row_len(const int32_t* lens, int b, int T) { return lens ? lens[b] : T; }
// the input position processed by row b at step s (s < len).
inline int step_pos(int s, int len, bool reverse) { return reverse ? len - 1 - s : s; }

// --- the recurrence on packed weights ---
// every step multiplies the rows still running by the same w_hh. A GEMM library packs its
// right-hand side in every call, which for [32,256] x [256,1024] costs about as much as the
// multiply itself; so an LSTM call packs w_hh once into panels of kPanel columns (zero past H),
// each thread owning the panels of a contiguous range of hidden units (all four gates of its
// units), and the whole step loop runs in one parallel region with one barrier per step.
template <class F>
struct Vec64;
template <>
struct Vec64<float> {
  typedef float type __attribute__((vector_size(64)));
};
template <>
struct Vec64<double> {
  typedef double type __attribute__((vector_size(64)));
};
template <class F>
constexpr int kLanes = 64 / int(sizeof(F));
template <class F>
constexpr int kPanel = 2 * kLanes<F>;  // columns per packed panel
constexpr int kPanelRows = 8;          // rows per kernel call (2 x 8 vector accumulators)

template <class F>
int panel_count(int H) {
  return (H + kPanel<F> - 1) / kPanel<F>;
}

// acc[r][0, kPanel) = sum_k A[r * lda + k] * P[k][0, kPanel) for r < R (P: K rows of kPanel).
template <class F, int R>
inline void panel_kernel(F* acc, const F* A, size_t lda, const F* P, int K) {
  using V = typename Vec64<F>::type;
  constexpr int L = kLanes<F>;
  V c0[R], c1[R];
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) c0[r] = c1[r] = V{};
  for (int k = 0; k < K; ++k) {
    V w0, w1;
    std::memcpy(&w0, P + size_t(k) * 2 * L, sizeof(V));
    std::memcpy(&w1, P + size_t(k) * 2 * L + L, sizeof(V));
#pragma GCC unroll 8
    for (int r = 0; r < R; ++r) {
      const F a = A[size_t(r) * lda + k];
      c0[r] += a * w0;
      c1[r] += a * w1;
    }
  }
#pragma GCC unroll 8
  for (int r = 0; r < R; ++r) {
    std::memcpy(acc + size_t(r) * 2 * L, &c0[r], sizeof(V));
    std::memcpy(acc + size_t(r) * 2 * L + L, &c1[r], sizeof(V));
  }
}

// rows i < n of A [n, K] (row stride lda) times one packed panel: store(i, acc row of kPanel).
template <class F, int R = kPanelRows, class Store>
void panel_rows(const F* A, size_t lda, const F* P, int K, int n, int i0, F* acc, const Store& store) {
  int i = i0;
  for (; i + R <= n; i += R) {
    panel_kernel<F, R>(acc, A + size_t(i) * lda, lda, P, K);
    for (int j = 0; j < R; ++j) store(i + j, acc + size_t(j) * kPanel<F>);
  }
  if constexpr (R > 1) panel_rows<F, R / 2>(A, lda, P, K, n, i, acc, store);
}

// the panels [p0, p1) of the forward layout: panel (q, p) holds w_hh rows q*H + p*kPanel + l
// (gate q, unit p*kPanel + l) as columns, so that h [n,H] x panel = those gate pre-activations.
template <class F>
void pack_forward(F* P, const F* w_hh, int H, int p0, int p1) {
  const int PW = kPanel<F>, NP = panel_count<F>(H);
  for (int q = 0; q < 4; ++q)
    for (int p = p0; p < p1; ++p) {
      F* panel = P + (size_t(q) * NP + p) * H * PW;
      const F* rows = w_hh + (size_t(q) * H + size_t(p) * PW) * H;
      const int w = std::min(PW, H - p * PW);
      // k outer: the panel is written in order while the w rows it reads stay in L1
      for (int k = 0; k < H; ++k) {
        F* dst = panel + size_t(k) * PW;
        for (int l = 0; l < w; ++l) dst[l] = rows[size_t(l) * H + k];
        for (int l = w; l < PW; ++l) dst[l] = F(0);
      }
    }
}
// the panels [p0, p1) of the backward layout: panel p holds w_hh columns p*kPanel + l (unit
// p*kPanel + l) over all 4H rows, so that dgates [n,4H] x panel = those units' dh.
template <class F>
void pack_backward(F* P, const F* w_hh, int H, int p0, int p1) {
  const int PW = kPanel<F>, G4 = 4 * H;
  for (int p = p0; p < p1; ++p) {
    F* panel = P + size_t(p) * G4 * PW;
    for (int k = 0; k < G4; ++k)
      for (int l = 0; l < PW; ++l) {
        const int u = p * PW + l;
        panel[size_t(k) * PW + l] = u < H ? w_hh[size_t(k) * H + u] : F(0);
      }
  }
}

// body(t, nt, sync) on every thread of one parallel region when the work is big, else once as
// body(0, 1, ...) on the calling thread; sync() is a barrier of that region (a no-op alone),
// at most `parts` threads (a thread without a panel would only wait at the barriers).
template <class Body>
void unit_parallel(bool big, int parts, const Body& body) {
  if (parts > 1 && go_parallel(big)) {
#pragma omp parallel num_threads(std::min(parts, omp_get_max_threads()))
    body(omp_get_thread_num(), omp_get_num_threads(), [] {
#pragma omp barrier
    });
  } else {
    body(0, 1, [] {});
  }
}
// hidden units [u0, u1) and panels [p0, p1) of thread t of nt.
struct UnitRange {
  int p0, p1, u0, u1;
  int n() const { return u1 - u0; }
};
template <class F>
UnitRange unit_range(int H, int t, int nt) {
  const int NP = panel_count<F>(H), p0 = NP * t / nt, p1 = NP * (t + 1) / nt;
  return {p0, p1, std::min(H, p0 * kPanel<F>), std::min(H, p1 * kPanel<F>)};
}

// rows sorted by length, longest first (stable counting sort), and the packed step layout.
template <class F>
void lstm_plan(LstmWork<F>& wk, const int32_t* lens, const LstmDims& d) {
  const int B = d.B, T = d.T;
  int32_t* cnt = wk.count.data();
  std::fill(cnt, cnt + T + 1, 0);
  for (int b = 0; b < B; b++) cnt[row_len(lens, b, T)]++;
  // start index of each length when lengths run from T down to 0
  int pos = 0;
  for (int l = T; l >= 0; l--) {
    const int n = cnt[l];
    cnt[l] = pos;
    pos += n;
  }
  for (int b = 0; b < B; b++) wk.order[cnt[row_len(lens, b, T)]++] = b;
  wk.off[0] = 0;
  int n = B;
  for (int s = 0; s < T; s++) {
    while (n > 0 && row_len(lens, wk.order[n - 1], T) <= s) n--;
    wk.nact[s] = n;
    wk.off[s + 1] = wk.off[s] + n;
  }
}
}  // namespace

namespace {
// the gate activations, new cell and output of rows i < n, units [u0, u1), at step s; writes h to
// out at each row's input position.
template <class F>
void lstm_cell(F* out, LstmWork<F>& wk, const int32_t* lens, const LstmDims& d, int s, int n, int u0, int u1) {
  const int T = d.T, H = d.H, G4 = 4 * H, nu = u1 - u0;
  if (nu <= 0) return;
  const int32_t* order = wk.order.data();
  const F* cp = s == 0 ? wk.c0s.data() : wk.c.data() + size_t(wk.off[s - 1]) * H;
  for (int i = 0; i < n; i++) {
    const size_t row = size_t(wk.off[s] + i);
    F* g = wk.gates.data() + row * G4;
    // vectorised gate math (Eigen's packet logistic/tanh)
    ArrMap<F> ig(g + u0, nu), fg(g + H + u0, nu), gg(g + 2 * H + u0, nu), og(g + 3 * H + u0, nu);
    ig = ig.logistic();
    fg = fg.logistic();
    gg = gg.tanh();
    og = og.logistic();
    ArrMap<F> cc(wk.c.data() + row * H + u0, nu), tc(wk.tanh_c.data() + row * H + u0, nu),
        hh(wk.h.data() + row * H + u0, nu);
    cc = fg * CArrMap<F>(cp + size_t(i) * H + u0, nu) + ig * gg;
    tc = cc.tanh();
    hh = og * tc;
    const int bb = order[i], t = step_pos(s, row_len(lens, bb, T), d.reverse);
    std::memcpy(out + (size_t(bb) * T + t) * H + u0, hh.data(), sizeof(F) * nu);
  }
}

// one step (T = 1, as when acting): one GEMM, no packing.
template <class F>
void lstm_single_step(F* out, LstmWork<F>& wk, const int32_t* lens, const F* w_hh, const LstmDims& d) {
  const int H = d.H, G4 = 4 * H, n = wk.nact[0];
  if (n == 0) return;
  gemm<true>(MapM<F>(wk.gates.data(), n, G4), CMapM<F>(wk.h0s.data(), n, H), CMapM<F>(w_hh, G4, H).transpose());
  lstm_cell(out, wk, lens, d, 0, n, 0, H);
}

// T >= 2 steps: w_hh packed once, each thread the gates and cells of its own units.
template <class F>
void lstm_step_loop(F* out, LstmWork<F>& wk, const int32_t* lens, const F* w_hh, const LstmDims& d) {
  const int T = d.T, H = d.H, G4 = 4 * H, PW = kPanel<F>, NP = panel_count<F>(H);
  g_gemm_flops.fetch_add(2 * uint64_t(wk.off[T]) * uint64_t(G4) * uint64_t(H), std::memory_order_relaxed);
  unit_parallel(double(wk.nact[0]) * G4 * H >= kParGemm, NP, [&](int th, int nth, auto sync) {
    const UnitRange ur = unit_range<F>(H, th, nth);
    F* P = wk.wpack.data();
    pack_forward(P, w_hh, H, ur.p0, ur.p1);
    alignas(64) F acc[kPanelRows * kPanel<F>];
    for (int s = 0; s < T; s++) {
      const int n = wk.nact[s];
      if (n == 0) break;  // lengths are sorted: nothing runs from here on
      // the rows still running are a prefix of the previous step's block
      const F* hp = s == 0 ? wk.h0s.data() : wk.h.data() + size_t(wk.off[s - 1]) * H;
      F* G = wk.gates.data() + size_t(wk.off[s]) * G4;
      for (int q = 0; q < 4; ++q)
        for (int p = ur.p0; p < ur.p1; ++p) {
          const int col = q * H + p * PW, w = std::min(PW, H - p * PW);
          panel_rows<F>(hp, H, P + (size_t(q) * NP + p) * H * PW, H, n, 0, acc, [&](int i, const F* a) {
            F* g = G + size_t(i) * G4 + col;
            for (int l = 0; l < w; ++l) g[l] += a[l];
          });
        }
      lstm_cell(out, wk, lens, d, s, n, ur.u0, ur.u1);
      sync();  // every unit's h of step s before step s + 1 reads them
    }
  });
}
}  // namespace

template <class F>
void lstm_forward(F* out, nd<F*> hn, nd<F*> cn, LstmWork<F>& wk, const F* x, const int32_t* lens, nd<const F*> h0,
                  nd<const F*> c0, const F* w_ih, const F* w_hh, const F* b, const LstmDims& d) {
  check_lstm(d, lens);
  wk.resize(d);
  lstm_plan(wk, lens, d);
  const int B = d.B, T = d.T, C = d.C, H = d.H, G4 = 4 * H;
  const int N = wk.off[T];
  const int32_t* order = wk.order.data();
  // gather the valid positions, then the input projection of all of them as one GEMM
  for (int s = 0; s < T; s++)
    for (int i = 0; i < wk.nact[s]; i++) {
      const int bb = order[i], t = step_pos(s, row_len(lens, bb, T), d.reverse);
      std::memcpy(wk.xp.data() + size_t(wk.off[s] + i) * C, x + (size_t(bb) * T + t) * C, sizeof(F) * C);
    }
  linear_forward(wk.gates.data(), wk.xp.data(), w_ih, b, N, C, G4);
  for (int i = 0; i < B; i++) {
    F* hs = wk.h0s.data() + size_t(i) * H;
    F* cs = wk.c0s.data() + size_t(i) * H;
    if (h0)
      std::memcpy(hs, h0 + size_t(order[i]) * H, sizeof(F) * H);
    else
      std::fill(hs, hs + H, F(0));
    if (c0)
      std::memcpy(cs, c0 + size_t(order[i]) * H, sizeof(F) * H);
    else
      std::fill(cs, cs + H, F(0));
  }
  if (N > 0 && T == 1)
    lstm_single_step(out, wk, lens, w_hh, d);
  else if (N > 0)
    lstm_step_loop(out, wk, lens, w_hh, d);
  // zero the padding positions of the output; the final state is the one after the last step
  for (int bb = 0; bb < B; bb++)
    for (int t = row_len(lens, bb, T); t < T; t++)
      std::fill(out + (size_t(bb) * T + t) * H, out + (size_t(bb) * T + t + 1) * H, F(0));
  for (int i = 0; i < B; i++) {
    const int len = row_len(lens, order[i], T);
    const size_t src = len == 0 ? 0 : size_t(wk.off[len - 1] + i) * H;
    if (hn)
      std::memcpy(hn + size_t(order[i]) * H, (len ? wk.h.data() + src : wk.h0s.data() + size_t(i) * H), sizeof(F) * H);
    if (cn)
      std::memcpy(cn + size_t(order[i]) * H, (len ? wk.c.data() + src : wk.c0s.data() + size_t(i) * H), sizeof(F) * H);
  }
}

template <class F>
void lstm_backward(nd<F*> dx, nd<F*> dh0, nd<F*> dc0, nd<F*> dw_ih, nd<F*> dw_hh, nd<F*> db, LstmWork<F>& wk,
                   nd<const F*> dout, nd<const F*> dhn, nd<const F*> dcn, const F* x, const int32_t* lens,
                   const F* w_ih, const F* w_hh, const LstmDims& d) {
  check_lstm(d, lens);
  if (wk.d.B != d.B || wk.d.T != d.T || wk.d.C != d.C || wk.d.H != d.H || wk.d.reverse != d.reverse)
    throw std::invalid_argument("lstm_backward: work does not hold a forward of these dims");
  const int B = d.B, T = d.T, C = d.C, H = d.H, G4 = 4 * H;
  const int N = wk.off[T];
  const int32_t* order = wk.order.data();
  F* dh = wk.dh.data();
  F* dc = wk.dc.data();
  // gradients wrt each row's final state wait (sorted) until that row's last step
  for (int i = 0; i < B; i++) {
    F* a = dh + size_t(i) * H;
    F* e = dc + size_t(i) * H;
    if (dhn)
      std::memcpy(a, dhn + size_t(order[i]) * H, sizeof(F) * H);
    else
      std::fill(a, a + H, F(0));
    if (dcn)
      std::memcpy(e, dcn + size_t(order[i]) * H, sizeof(F) * H);
    else
      std::fill(e, e + H, F(0));
  }
  if (N > 0) {  // (rows of length 0 only pass their final-state gradient on, below)
    const int NP = panel_count<F>(H);
    g_gemm_flops.fetch_add(2 * uint64_t(N) * uint64_t(G4) * uint64_t(H), std::memory_order_relaxed);
    unit_parallel(double(wk.nact[0]) * G4 * H >= kParGemm, NP, [&](int th, int nth, auto sync) {
      const UnitRange ur = unit_range<F>(H, th, nth);
      const int PW = kPanel<F>, u0 = ur.u0, nu = ur.n();
      F* P = wk.wpack.data();
      pack_backward(P, w_hh, H, ur.p0, ur.p1);
      alignas(64) F acc[kPanelRows * kPanel<F>];
      for (int s = T - 1; s >= 0; s--) {
        const int n = wk.nact[s];
        if (n == 0) continue;
        const F* G = wk.gates.data() + size_t(wk.off[s]) * G4;
        F* DG = wk.dgates.data() + size_t(wk.off[s]) * G4;
        const F* cp = s == 0 ? wk.c0s.data() : wk.c.data() + size_t(wk.off[s - 1]) * H;
        for (int i = 0; nu > 0 && i < n; i++) {
          const size_t row = size_t(wk.off[s] + i);
          const F* g = G + size_t(i) * G4;
          CArrMap<F> ig(g + u0, nu), fg(g + H + u0, nu), gg(g + 2 * H + u0, nu), og(g + 3 * H + u0, nu);
          CArrMap<F> cprev(cp + size_t(i) * H + u0, nu);
          CArrMap<F> tc(wk.tanh_c.data() + row * H + u0, nu);
          ArrMap<F> dhr(dh + size_t(i) * H + u0, nu), dcr(dc + size_t(i) * H + u0, nu);
          F* dg = DG + size_t(i) * G4;
          if (dout) {
            const int bb = order[i], t = step_pos(s, row_len(lens, bb, T), d.reverse);
            dhr += CArrMap<F>(dout + (size_t(bb) * T + t) * H + u0, nu);
          }
          dcr += dhr * og * (F(1) - tc * tc);  // dc_t
          ArrMap<F>(dg + u0, nu) = dcr * gg * ig * (F(1) - ig);
          ArrMap<F>(dg + H + u0, nu) = dcr * cprev * fg * (F(1) - fg);
          ArrMap<F>(dg + 2 * H + u0, nu) = dcr * ig * (F(1) - gg * gg);
          ArrMap<F>(dg + 3 * H + u0, nu) = dhr * tc * og * (F(1) - og);
          dcr *= fg;  // dc_{t-1}
        }
        sync();  // every unit's dgates of step s before the product reads them
        // dh_{s-1} of the running rows, this thread's units; the others keep their pending
        // final-state gradient
        for (int p = ur.p0; p < ur.p1; ++p) {
          const int col = p * PW, w = std::min(PW, H - col);
          panel_rows<F>(DG, G4, P + size_t(p) * G4 * PW, G4, n, 0, acc,
                        [&](int i, const F* a) { std::memcpy(dh + size_t(i) * H + col, a, sizeof(F) * w); });
        }
      }
    });
  }
  for (int i = 0; i < B; i++) {
    if (dh0) MapV<F>(dh0 + size_t(order[i]) * H, H) += CMapV<F>(dh + size_t(i) * H, H);
    if (dc0) MapV<F>(dc0 + size_t(order[i]) * H, H) += CMapV<F>(dc + size_t(i) * H, H);
  }
  if (N == 0) return;
  // weight gradients as single GEMMs over all packed positions
  if (dw_hh) {
    for (int s = 0; s < T; s++) {
      const F* hp = s == 0 ? wk.h0s.data() : wk.h.data() + size_t(wk.off[s - 1]) * H;
      std::memcpy(wk.hprev.data() + size_t(wk.off[s]) * H, hp, sizeof(F) * size_t(wk.nact[s]) * H);
    }
    gemm<true>(MapM<F>(dw_hh, G4, H), CMapM<F>(wk.dgates.data(), N, G4).transpose(), CMapM<F>(wk.hprev.data(), N, H));
  }
  linear_backward<F>(nullptr, dw_ih, db, wk.dgates.data(), wk.xp.data(), w_ih, N, C, G4);
  if (dx) {
    gemm<false>(MapM<F>(wk.dxp.data(), N, C), CMapM<F>(wk.dgates.data(), N, G4), CMapM<F>(w_ih, G4, C));
    for (int s = 0; s < T; s++)
      for (int i = 0; i < wk.nact[s]; i++) {
        const int bb = order[i], t = step_pos(s, row_len(lens, bb, T), d.reverse);
        MapV<F>(dx + (size_t(bb) * T + t) * C, C) += CMapV<F>(wk.dxp.data() + size_t(wk.off[s] + i) * C, C);
      }
  }
}

// ============================================================================= gaussian
template <class F>
void gaussian_params_forward(F* mu, F* sigma, const F* raw, int B, int D) {
  for (int b = 0; b < B; b++)
    for (int j = 0; j < D; j++) {
      mu[size_t(b) * D + j] = raw[size_t(b) * 2 * D + j];
      sigma[size_t(b) * D + j] = softplus(raw[size_t(b) * 2 * D + D + j]) + F(kSigmaMin);
    }
}
template <class F>
void gaussian_params_backward(F* draw, nd<const F*> dmu, nd<const F*> dsigma, const F* raw, int B, int D) {
  for (int b = 0; b < B; b++)
    for (int j = 0; j < D; j++) {
      if (dmu) draw[size_t(b) * 2 * D + j] += dmu[size_t(b) * D + j];
      if (dsigma) draw[size_t(b) * 2 * D + D + j] += dsigma[size_t(b) * D + j] * sigm(raw[size_t(b) * 2 * D + D + j]);
    }
}
template <class F>
void gaussian_sample_forward(F* z, const F* mu, const F* sigma, const F* eps, size_t N) {
  for (size_t i = 0; i < N; i++) z[i] = mu[i] + sigma[i] * eps[i];
}
template <class F>
void gaussian_sample_backward(nd<F*> dmu, nd<F*> dsigma, const F* dz, const F* eps, size_t N) {
  for (size_t i = 0; i < N; i++) {
    if (dmu) dmu[i] += dz[i];
    if (dsigma) dsigma[i] += dz[i] * eps[i];
  }
}
template <class F>
void gaussian_kl_forward(F* kl, const F* mu_q, const F* s_q, const F* mu_p, const F* s_p, int B, int D) {
  for (int b = 0; b < B; b++) {
    F sum = 0;
    for (int j = 0; j < D; j++) {
      const size_t i = size_t(b) * D + j;
      const F dm = mu_q[i] - mu_p[i];
      sum += std::log(s_p[i] / s_q[i]) + (s_q[i] * s_q[i] + dm * dm) / (F(2) * s_p[i] * s_p[i]) - F(0.5);
    }
    kl[b] = sum;
  }
}
template <class F>
void gaussian_kl_backward(nd<F*> dmu_q, nd<F*> ds_q, nd<F*> dmu_p, nd<F*> ds_p, const F* dkl, const F* mu_q,
                          const F* s_q, const F* mu_p, const F* s_p, int B, int D) {
  for (int b = 0; b < B; b++) {
    const F g = dkl[b];
    for (int j = 0; j < D; j++) {
      const size_t i = size_t(b) * D + j;
      const F dm = mu_q[i] - mu_p[i];
      const F ivp2 = F(1) / (s_p[i] * s_p[i]);
      if (dmu_q) dmu_q[i] += g * dm * ivp2;
      if (dmu_p) dmu_p[i] -= g * dm * ivp2;
      if (ds_q) ds_q[i] += g * (s_q[i] * ivp2 - F(1) / s_q[i]);
      if (ds_p) ds_p[i] += g * (F(1) / s_p[i] - (s_q[i] * s_q[i] + dm * dm) * ivp2 / s_p[i]);
    }
  }
}

// ============================================================================= logistic mixture
namespace {
constexpr int kMaxMix = 64;

void check_mix(const int32_t* target, int B, int A, int K, int NB) {
  if (K < 1 || K > kMaxMix)
    throw std::invalid_argument("logistic_mixture: " + std::to_string(K) + " components, supported 1.." +
                                std::to_string(kMaxMix));
  if (NB < 2) throw std::invalid_argument("logistic_mixture: needs at least 2 bins");
  if (target)
    for (size_t i = 0; i < size_t(B) * A; i++)
      if (target[i] < 0 || target[i] >= NB)
        throw std::out_of_range("logistic_mixture: target bin " + std::to_string(target[i]) + " at row " +
                                std::to_string(i / A) + " dim " + std::to_string(i % A) + " is outside [0," +
                                std::to_string(NB) + ")");
}

}  // namespace

namespace {
// rows of (row, action dim) pairs evaluated together so the component math runs on flat
// arrays of rows*K values with Eigen's vectorised exp/log/logistic. fills logp[rows] and, when
// dparams is given, accumulates the backward for dlogp.
constexpr int kMixChunk = 512;  // values (rows * K) per chunk, on the stack

template <class F>
void mix_chunk(F* logp, F* dparams, const F* dlogp, const F* params, const int32_t* target, int rows, int K, int NB,
               F ls_min) {
  using A = Eigen::Array<F, Eigen::Dynamic, 1>;
  using M = Eigen::Map<A>;
  const int n = rows * K;
  alignas(64) F mu_[kMixChunk], lsr_[kMixChunk], x_[kMixChunk], lg_[kMixChunk], lp_[kMixChunk], dmu_[kMixChunk],
      dls_[kMixChunk], e_[kMixChunk];
  alignas(64) F edge_lo_[kMixChunk], edge_hi_[kMixChunk];
  const F hw = F(1) / F(NB - 1);
  for (int r = 0; r < rows; r++) {
    const F* P = params + size_t(r) * 3 * K;
    const int t = target[r];
    const F xc = F(bin_center(t, NB));
    for (int k = 0; k < K; k++) {
      const int e = r * K + k;
      lg_[e] = P[k];
      mu_[e] = P[K + k];
      lsr_[e] = P[2 * K + k];
      x_[e] = xc;
      edge_lo_[e] = t == 0 ? F(1) : F(0);
      edge_hi_[e] = t == NB - 1 ? F(1) : F(0);
    }
  }
  M mu(mu_, n), lsr(lsr_, n), x(x_, n), lg(lg_, n), lp(lp_, n), dmu(dmu_, n), dls(dls_, n), ex(e_, n);
  M lo(edge_lo_, n), hi(edge_hi_, n);
  const auto softplus_v = [](const auto& v) { return v.cwiseMax(F(0)) + (-v.abs()).exp().log1p(); };
  // component log-probabilities and their derivatives wrt the mean and the raw log-scale.
  // temporaries live in stack buffers (Maps), so nothing is allocated.
  {
    alignas(64) F buf[15][kMixChunk];
    int nb = 0;
    auto tmp = [&]() { return M(buf[nb++], n); };
    M ls = tmp(), inv = tmp(), cen = tmp(), p = tmp(), m = tmp(), sp = tmp(), sm = tmp(), snp = tmp(), snm = tmp(),
      delta = tmp(), dpm = tmp(), dmm = tmp(), z = tmp(), dz = tmp(), a = tmp();
    ls = lsr.cwiseMax(ls_min);
    inv = (-ls).exp();
    cen = x - mu;
    p = inv * (cen + hw);
    m = inv * (cen - hw);
    // 1/(1+e^-x) through Eigen's exp: its packet logistic<float> has relative errors up to
    // ~5e-5 in the tails, which matter for the cdf differences and logs here.
    sp = F(1) / (F(1) + (-p).exp());
    sm = F(1) / (F(1) + (-m).exp());
    snp = F(1) / (F(1) + p.exp());
    snm = F(1) / (F(1) + m.exp());
    delta = (m > F(0)).select(snm - snp, sp - sm);
    dpm = sp * snp / delta;
    dmm = -sm * snm / delta;
    z = inv * cen;
    dz = F(1) - F(2) / (F(1) + (-z).exp());
    // middle bins (mass above 1e-5: log of the cdf difference; else density times bin width),
    // then edge bins: log sigmoid(p) at bin 0, log(1 - sigmoid(m)) at bin NB-1
    const F log_half_bins = F(std::log((NB - 1) / 2.0));
    lp = (delta > F(1e-5)).select(delta.log(), z - ls - F(2) * softplus_v(z) - log_half_bins);
    a = (delta > F(1e-5)).select(dpm + dmm, dz);
    dls = (delta > F(1e-5)).select(-(p * dpm + m * dmm), F(-1) - z * dz);
    lp = (lo > F(0)).select(p - softplus_v(p), (hi > F(0)).select(-softplus_v(m), lp));
    a = (lo > F(0)).select(snp, (hi > F(0)).select(-sm, a));
    dls = (lo > F(0)).select(-p * snp, (hi > F(0)).select(m * sm, dls));
    dmu = -inv * a;
    dls = (lsr < ls_min).select(F(0), dls);
  }
  // mixture: logp = logsumexp_k(log_softmax(logits)_k + lp_k), per row
  alignas(64) F lse_[kMixChunk];  // per row (rows <= kMixChunk)
  for (int r = 0; r < rows; r++) {
    F mx = lg_[r * K];
    for (int k = 1; k < K; k++) mx = std::max(mx, lg_[r * K + k]);
    lse_[r] = mx;
    for (int k = 0; k < K; k++) e_[r * K + k] = lg_[r * K + k] - mx;
  }
  ex = ex.exp();  // exp(logit - max)
  for (int r = 0; r < rows; r++) {
    F sum = 0;
    for (int k = 0; k < K; k++) sum += e_[r * K + k];
    const F inv_sum = F(1) / sum;
    lse_[r] += std::log(sum);
    for (int k = 0; k < K; k++) {
      e_[r * K + k] *= inv_sum;                    // softmax(logits)_k
      lp_[r * K + k] += lg_[r * K + k] - lse_[r];  // L_k
    }
  }
  // L_k -> logp per row, and responsibilities exp(L_k - logp) into lg_ (logits no longer needed)
  for (int r = 0; r < rows; r++) {
    F lm = lp_[r * K];
    for (int k = 1; k < K; k++) lm = std::max(lm, lp_[r * K + k]);
    lse_[r] = lm;
    for (int k = 0; k < K; k++) lg_[r * K + k] = lp_[r * K + k] - lm;
  }
  lg = lg.exp();
  for (int r = 0; r < rows; r++) {
    F sum = 0;
    for (int k = 0; k < K; k++) sum += lg_[r * K + k];
    const F l = lse_[r] + std::log(sum);
    if (logp) logp[r] = l;
    if (dparams) {
      const F gr = dlogp[r], inv_sum = F(1) / sum;
      F* D = dparams + size_t(r) * 3 * K;
      for (int k = 0; k < K; k++) {
        const int e = r * K + k;
        const F resp = lg_[e] * inv_sum;  // posterior weight of component k
        D[k] += gr * (resp - e_[e]);
        D[K + k] += gr * resp * dmu_[e];
        D[2 * K + k] += gr * resp * dls_[e];
      }
    }
  }
}

template <class F>
void mix_all(F* logp, F* dparams, const F* dlogp, const F* params, const int32_t* target, int N, int K, int NB,
             double ls_min) {
  const int rows = std::max(1, kMixChunk / K);
  const int chunks = (N + rows - 1) / rows;
  parallel_for(chunks > 8, chunks, [&](int c) {
    const int r0 = c * rows, nr = std::min(rows, N - r0);
    mix_chunk<F>(logp ? logp + r0 : nullptr, dparams ? dparams + size_t(r0) * 3 * K : nullptr,
                 dlogp ? dlogp + r0 : nullptr, params + size_t(r0) * 3 * K, target + r0, nr, K, NB, F(ls_min));
  });
}
}  // namespace

template <class F>
void logistic_mixture_forward(F* logp, const F* params, const int32_t* target, int B, int A, int K, int NB,
                              double ls_min) {
  check_mix(target, B, A, K, NB);
  mix_all<F>(logp, nullptr, nullptr, params, target, B * A, K, NB, ls_min);
}

template <class F>
void logistic_mixture_backward(F* dparams, const F* dlogp, const F* params, const int32_t* target, int B, int A, int K,
                               int NB, double ls_min) {
  check_mix(target, B, A, K, NB);
  mix_all<F>(nullptr, dparams, dlogp, params, target, B * A, K, NB, ls_min);
}

template <class F>
void logistic_mixture_sample(int32_t* bins, const F* params, Rng& rng, int B, int A, int K, int NB, double ls_min) {
  check_mix(nullptr, B, A, K, NB);
  for (int r = 0; r < B * A; r++) {
    const F* P = params + size_t(r) * 3 * K;
    F mx = P[0];
    for (int k = 1; k < K; k++) mx = std::max(mx, P[k]);
    double tot = 0;
    for (int k = 0; k < K; k++) tot += std::exp(double(P[k] - mx));
    double u = rng.uniform() * tot;
    int k = 0;
    for (; k < K - 1; k++) {
      u -= std::exp(double(P[k] - mx));
      if (u <= 0) break;
    }
    const double ls = std::max(double(P[2 * K + k]), ls_min);
    const double v = rng.uniform();
    double x = double(P[K + k]) + std::exp(ls) * (std::log(v) - std::log1p(-v));
    x = std::clamp(x, -1.0, 1.0);
    bins[r] = value_to_bin(x, NB);
  }
}

template <class F>
void logistic_mixture_mode(int32_t* bins, const F* params, int B, int A, int K, int NB, double ls_min) {
  check_mix(nullptr, B, A, K, NB);
  const double hw = 1.0 / (NB - 1);
  auto sig = [](double v) { return 1.0 / (1.0 + std::exp(-v)); };
  for (int r = 0; r < B * A; r++) {
    const F* P = params + size_t(r) * 3 * K;
    double mx = P[0];
    for (int k = 1; k < K; k++) mx = std::max(mx, double(P[k]));
    double pi[kMaxMix], inv_s[kMaxMix], se = 0;
    for (int k = 0; k < K; k++) {
      pi[k] = std::exp(double(P[k]) - mx);
      se += pi[k];
      inv_s[k] = std::exp(-std::max(double(P[2 * K + k]), ls_min));
    }
    int best = 0;
    double best_mass = -1;
    for (int i = 0; i < NB; i++) {
      // every bin, the edge bins too, counts only its own width [x - hw, x + hw]
      const double x = bin_center(i, NB);
      double mass = 0;
      for (int k = 0; k < K; k++) {
        const double c = x - double(P[K + k]);
        const double p = inv_s[k] * (c + hw), m = inv_s[k] * (c - hw);
        mass += pi[k] * (m > 0 ? sig(-m) - sig(-p) : sig(p) - sig(m));  // the side without cancellation
      }
      if (mass > best_mass) best_mass = mass, best = i;
    }
    bins[r] = best;
  }
}

// ============================================================================= instantiations
#define MCIL_NN_INSTANTIATE(F)                                                                                       \
  template void linear_forward<F>(F*, const F*, const F*, const F*, int, int, int);                                  \
  template void linear_backward<F>(F*, F*, F*, const F*, const F*, const F*, int, int, int);                         \
  template void relu_forward<F>(F*, const F*, size_t);                                                               \
  template void relu_backward<F>(F*, const F*, const F*, size_t);                                                    \
  template void tanh_forward<F>(F*, const F*, size_t);                                                               \
  template void tanh_backward<F>(F*, const F*, const F*, size_t);                                                    \
  template void sigmoid_forward<F>(F*, const F*, size_t);                                                            \
  template void sigmoid_backward<F>(F*, const F*, const F*, size_t);                                                 \
  template void softplus_forward<F>(F*, const F*, size_t);                                                           \
  template void softplus_backward<F>(F*, const F*, const F*, size_t);                                                \
  template void concat_forward<F>(F*, const Cols<F>*, int, int);                                                     \
  template void concat_backward<F>(const DCols<F>*, int, const F*, int);                                             \
  template struct Conv2dWork<F>;                                                                                     \
  template void conv2d_forward<F>(F*, Conv2dWork<F>&, const F*, const F*, const F*, const Conv2dShape&);             \
  template void conv2d_forward_u8<F>(F*, Conv2dWork<F>&, const uint8_t*, F, const F*, const F*, const Conv2dShape&); \
  template void conv2d_backward<F>(F*, F*, F*, Conv2dWork<F>&, const F*, const F*, const F*, const Conv2dShape&);    \
  template void conv2d_backward_u8<F>(F*, F*, Conv2dWork<F>&, const F*, const uint8_t*, F, const Conv2dShape&);      \
  template void spatial_softmax_forward<F>(F*, F*, const F*, int, int, int, int);                                    \
  template void spatial_softmax_backward<F>(F*, const F*, const F*, int, int, int, int);                             \
  template void embedding_mean_forward<F>(F*, const int32_t*, const int32_t*, const F*, int, int, int, int);         \
  template void embedding_mean_backward<F>(F*, const F*, const int32_t*, const int32_t*, int, int, int, int);        \
  template struct LstmWork<F>;                                                                                       \
  template void lstm_forward<F>(F*, F*, F*, LstmWork<F>&, const F*, const int32_t*, const F*, const F*, const F*,    \
                                const F*, const F*, const LstmDims&);                                                \
  template void lstm_backward<F>(F*, F*, F*, F*, F*, F*, LstmWork<F>&, const F*, const F*, const F*, const F*,       \
                                 const int32_t*, const F*, const F*, const LstmDims&);                               \
  template void gaussian_params_forward<F>(F*, F*, const F*, int, int);                                              \
  template void gaussian_params_backward<F>(F*, const F*, const F*, const F*, int, int);                             \
  template void gaussian_sample_forward<F>(F*, const F*, const F*, const F*, size_t);                                \
  template void gaussian_sample_backward<F>(F*, F*, const F*, const F*, size_t);                                     \
  template void gaussian_kl_forward<F>(F*, const F*, const F*, const F*, const F*, int, int);                        \
  template void gaussian_kl_backward<F>(F*, F*, F*, F*, const F*, const F*, const F*, const F*, const F*, int, int); \
  template void logistic_mixture_forward<F>(F*, const F*, const int32_t*, int, int, int, int, double);               \
  template void logistic_mixture_backward<F>(F*, const F*, const F*, const int32_t*, int, int, int, int, double);    \
  template void logistic_mixture_sample<F>(int32_t*, const F*, Rng&, int, int, int, int, double);                    \
  template void logistic_mixture_mode<F>(int32_t*, const F*, int, int, int, int, double);

MCIL_NN_INSTANTIATE(float)
MCIL_NN_INSTANTIATE(double)

}  // namespace mcil::nn
