// layers: each a pair of plain functions x_forward / x_backward with mirrored arguments on raw
// row-major pointers. backward ACCUMULATES (+=) into input and parameter gradients (zero them
// yourself, e.g. Params::zero_grad); a gradient pointer may be nullptr when that gradient is not
// wanted (documented per layer). nothing here allocates except LstmWork::resize and
// Conv2dWork::resize (both grow only), whose objects the caller owns. templates are
// instantiated for float (training) and double (finite-difference checks).
//
// legend: B rows (batch; B*T when a time axis is folded into rows), T time, C in-features,
// OC out-features, H hidden, D gaussian dims, A action dims, K mixture components, NB bins,
// L tokens, V vocabulary, E embedding width. images are NHWC: [B, H, W, C].
#pragma once
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <type_traits>
#include <vector>

#include "nn/params.h"

namespace mcil::nn {

// nullable pointer arguments are non-deduced (nd<>), so passing nullptr works without naming F.
template <class T>
using nd = std::type_identity_t<T>;

// ---------------------------------------------------------------------------------------------
// linear: out[B,OC] = inp[B,C] w[OC,C]^T + b[OC]     (weight layout as PyTorch nn.Linear)
// b may be nullptr (no bias). backward: dinp, dw, db each nullable.
template <class F>
void linear_forward(F* out, const F* inp, const F* w, nd<const F*> b, int B, int C, int OC);
template <class F>
void linear_backward(nd<F*> dinp, nd<F*> dw, nd<F*> db, const F* dout, const F* inp, const F* w, int B, int C, int OC);

// ---------------------------------------------------------------------------------------------
// elementwise activations over N values. out may alias inp in forward. relu/tanh/sigmoid
// backward read the forward OUTPUT; softplus backward reads the forward INPUT.
template <class F>
void relu_forward(F* out, const F* inp, size_t N);
template <class F>
void relu_backward(F* dinp, const F* out, const F* dout, size_t N);
template <class F>
void tanh_forward(F* out, const F* inp, size_t N);
template <class F>
void tanh_backward(F* dinp, const F* out, const F* dout, size_t N);
template <class F>
void sigmoid_forward(F* out, const F* inp, size_t N);
template <class F>
void sigmoid_backward(F* dinp, const F* out, const F* dout, size_t N);
// softplus(x) = log(1 + e^x), computed stably.
template <class F>
void softplus_forward(F* out, const F* inp, size_t N);
template <class F>
void softplus_backward(F* dinp, const F* inp, const F* dout, size_t N);

// ---------------------------------------------------------------------------------------------
// concat along features, with optional broadcast of a block over consecutive rows.
// a block of `width` columns; `repeat` consecutive output rows share one input row, so
// repeat = T broadcasts a per-sequence [B/T, width] input over the T steps of [B, width].
// out[B, sum widths]. in backward, a block whose dx is nullptr gets no gradient; repeated rows
// are summed into their one input row.
template <class F>
struct Cols {
  const F* x;
  int width;
  int repeat = 1;
};
template <class F>
struct DCols {
  F* dx;
  int width;
  int repeat = 1;
};
template <class F>
void concat_forward(F* out, const Cols<F>* blocks, int n_blocks, int B);
template <class F>
void concat_backward(const DCols<F>* blocks, int n_blocks, const F* dout, int B);
template <class F>
inline void concat_forward(F* out, std::initializer_list<Cols<std::type_identity_t<F>>> blocks, int B) {
  concat_forward(out, blocks.begin(), static_cast<int>(blocks.size()), B);
}
template <class F>
inline void concat_backward(std::initializer_list<DCols<F>> blocks, const F* dout, int B) {
  concat_backward(blocks.begin(), static_cast<int>(blocks.size()), dout, B);
}

// ---------------------------------------------------------------------------------------------
// 2-D convolution, NHWC, as an implicit GEMM over blocks of whole images.
//   inp [B,H,W,C], w [OC,KH,KW,C] (note: PyTorch's Conv2d weight is [OC,C,KH,KW]; use
//   w_torch.permute(0,2,3,1)), b [OC] (nullable), out [B,OH,OW,OC],
//   OH = (H + 2 pad - KH) / stride + 1, zero padding.
// the batch is cut into blocks of Conv2dWork::block images (an im2col block of about 256 KB, so
// it stays in L2); OpenMP threads take whole blocks, each im2col's its block into its own
// scratch ([rows, KH*KW*C], contiguous KW*C runs copied at once) and runs one single-threaded
// GEMM on it. backward recomputes the im2col block from `inp` (no [B*OH*OW, KH*KW*C] buffer is
// ever kept), accumulates dW/db in per-thread partials that are summed in thread order at the
// end (deterministic for a fixed thread count), and scatters dcol = dout w back onto dinp per
// block (blocks hold whole images, so no two threads write the same dinp row).
// `_u8` variants read uint8 images and convert on the fly (x = scale * pixel, the first layer on
// camera frames: no float copy of the frames).
struct Conv2dShape {
  int B = 0, H = 0, W = 0, C = 0;  // input
  int OC = 0, KH = 0, KW = 0, stride = 1, pad = 0;
  int OH() const { return (H + 2 * pad - KH) / stride + 1; }
  int OW() const { return (W + 2 * pad - KW) / stride + 1; }
  size_t out_size() const { return size_t(B) * OH() * OW() * OC; }
  size_t in_size() const { return size_t(B) * H * W * C; }
  size_t weight_size() const { return size_t(OC) * KH * KW * C; }
};
// per-thread scratch of conv2d, sized by resize() (grows only: no allocation once it has seen
// the largest shape and thread count). forward and backward call resize themselves.
template <class F>
struct Conv2dWork {
  int threads = 0;      // per-thread slices
  size_t col_n = 0;     // floats per thread slice of col / dcol
  size_t grad_n = 0;    // floats per thread slice of dwb
  std::vector<F> col;   // [threads, col_n] im2col blocks
  std::vector<F> dcol;  // [threads, col_n] backward: dout w of a block
  std::vector<F> dwb;   // [threads, OC*KH*KW*C + OC] backward: dW, db partials
  // images per block for shape s (>= 1, <= B).
  static int block(const Conv2dShape& s);
  void resize(const Conv2dShape& s);
};
template <class F>
void conv2d_forward(F* out, Conv2dWork<F>& work, const F* inp, const F* w, nd<const F*> b, const Conv2dShape& s);
template <class F>
void conv2d_forward_u8(F* out, Conv2dWork<F>& work, const uint8_t* inp, nd<F> scale, const F* w, nd<const F*> b,
                       const Conv2dShape& s);
// dout [B,OH,OW,OC]; inp: the forward's input. dinp, dw, db accumulate, each nullable.
template <class F>
void conv2d_backward(nd<F*> dinp, nd<F*> dw, nd<F*> db, Conv2dWork<F>& work, const F* dout, const F* inp, const F* w,
                     const Conv2dShape& s);
// uint8 input: no input gradient.
template <class F>
void conv2d_backward_u8(nd<F*> dw, nd<F*> db, Conv2dWork<F>& work, const F* dout, const uint8_t* inp, nd<F> scale,
                        const Conv2dShape& s);

// ---------------------------------------------------------------------------------------------
// spatial softmax (Levine et al. 2016, no temperature): inp [B,H,W,C] NHWC → out [B,2C].
// per channel c a softmax over the H*W positions, then the expected image coordinates
//   out[b,2c] = E[x], out[b,2c+1] = E[y],  x = -1 + 2 w/(W-1) (column), y = -1 + 2 h/(H-1) (row)
// (a side of length 1 has coordinate 0). probs [B,H*W,C] is written by forward for backward.
template <class F>
void spatial_softmax_forward(F* out, F* probs, const F* inp, int B, int H, int W, int C);
template <class F>
void spatial_softmax_backward(F* dinp, const F* dout, const F* probs, int B, int H, int W, int C);

// ---------------------------------------------------------------------------------------------
// embedding lookup with mean pooling over a padded token sequence.
//   table [V,E], tokens [B,L], lens [B] with 0 <= lens[b] <= L (positions >= lens[b] are padding,
//   never read), out[b] = mean_{l < lens[b]} table[tokens[b,l]], zeros when lens[b] == 0.
// throws std::out_of_range naming the row/position on a token outside [0,V) or a bad length.
template <class F>
void embedding_mean_forward(F* out, const int32_t* tokens, const int32_t* lens, const F* table, int B, int L, int V,
                            int E);
template <class F>
void embedding_mean_backward(F* dtable, const F* dout, const int32_t* tokens, const int32_t* lens, int B, int L, int V,
                             int E);

// ---------------------------------------------------------------------------------------------
// LSTM unrolled over masked variable-length sequences, PyTorch gate order (i, f, g, o):
//   [i f g o] = x_t w_ih^T + h_{t-1} w_hh^T + b,  i,f,o = sigmoid, g = tanh
//   c_t = f * c_{t-1} + i * g,  h_t = o * tanh(c_t)
// weights: w_ih [4H,C], w_hh [4H,H], b [4H]. ONE bias: PyTorch's bias_ih + bias_hh (a reference
// sets bias_ih = b, bias_hh = 0; then grad(bias_ih) == grad(bias_hh) == db).
// sequences: x [B,T,C] batch-major, lens [B] (nullptr: all T; 0 <= lens[b] <= T). row b uses
// positions t < lens[b]; reverse = true runs each row from t = lens[b]-1 down to 0 (the backward
// half of a bidirectional LSTM, as PyTorch on packed sequences).
// out [B,T,H]: h at each valid position (aligned to the input position), 0 at padding.
// h0, c0 [B,H]: initial state (nullptr: zeros). hn, cn [B,H] (nullable): state after each row's
// last valid step (= h0/c0 when lens[b] == 0).
// the input projection of all valid positions is one GEMM; each step multiplies the rows still
// running by w_hh ([n,H]x[H,4H]), packed once per call, in one parallel region over the hidden
// units; backward's dW_ih and dW_hh are one GEMM each over all steps.
struct LstmDims {
  int B = 0, T = 0, C = 0, H = 0;
  bool reverse = false;
};
// saved activations + backward scratch, sized once (resize only grows; no allocation when the
// dims do not exceed the largest seen). one per LSTM layer and direction.
// internally rows are sorted by length (longest first) and positions are PACKED step by step:
// step s holds the nact[s] rows still running, at rows off[s] .. off[s] + nact[s] of the packed
// buffers, so no GEMM is spent on padding (as PyTorch's packed sequences).
template <class F>
struct LstmWork {
  LstmDims d;
  std::vector<int32_t> order;   // [B] sorted position -> row
  std::vector<int32_t> nact;    // [T] rows still running at step s
  std::vector<int32_t> off;     // [T+1] packed row offset of step s
  std::vector<int32_t> count;   // [T+1] counting-sort scratch
  std::vector<F> xp;            // [N,C] packed inputs (N = sum of lengths <= B*T)
  std::vector<F> gates;         // [N,4H] packed x w_ih^T + h w_hh^T + b, then activated (i,f,g,o)
  std::vector<F> h, c, tanh_c;  // [N,H] packed state after each step, and tanh(c)
  std::vector<F> h0s, c0s;      // [B,H] initial state in sorted order
  std::vector<F> dgates;        // [N,4H] backward scratch
  std::vector<F> hprev;         // [N,H] backward scratch: the state each step started from
  std::vector<F> dxp;           // [N,C] backward scratch
  std::vector<F> dh, dc;        // [B,H] backward scratch, sorted order
  std::vector<F> wpack;         // w_hh packed in column panels for the step loop (layers.cc)
  void resize(const LstmDims& d);
};
template <class F>
void lstm_forward(F* out, nd<F*> hn, nd<F*> cn, LstmWork<F>& work, const F* x, const int32_t* lens, nd<const F*> h0,
                  nd<const F*> c0, const F* w_ih, const F* w_hh, const F* b, const LstmDims& d);
// dout [B,T,H] (nullable = 0), dhn/dcn [B,H] (nullable = 0): gradients of the outputs.
// dx [B,T,C], dh0/dc0 [B,H], dw_ih, dw_hh, db: accumulated, each nullable.
// `work` must hold the forward of the same x/lens/dims.
template <class F>
void lstm_backward(nd<F*> dx, nd<F*> dh0, nd<F*> dc0, nd<F*> dw_ih, nd<F*> dw_hh, nd<F*> db, LstmWork<F>& work,
                   nd<const F*> dout, nd<const F*> dhn, nd<const F*> dcn, const F* x, const int32_t* lens,
                   const F* w_ih, const F* w_hh, const LstmDims& d);

// ---------------------------------------------------------------------------------------------
// diagonal gaussian.
// scale parameterisation: sigma = softplus(pre) + kSigmaMin.
inline constexpr double kSigmaMin = 1e-4;
// raw [B,2D] = [mean (D) | pre-scale (D)] per row → mu [B,D], sigma [B,D].
template <class F>
void gaussian_params_forward(F* mu, F* sigma, const F* raw, int B, int D);
template <class F>
void gaussian_params_backward(F* draw, nd<const F*> dmu, nd<const F*> dsigma, const F* raw, int B, int D);
// reparameterised sample z = mu + sigma * eps over N values; eps ~ N(0,1) drawn by the caller
// (Rng::fill_normal) and kept for backward. dmu, dsigma nullable.
template <class F>
void gaussian_sample_forward(F* z, const F* mu, const F* sigma, const F* eps, size_t N);
template <class F>
void gaussian_sample_backward(nd<F*> dmu, nd<F*> dsigma, const F* dz, const F* eps, size_t N);
// kl[B] = sum_d KL( N(mu_q, s_q^2) || N(mu_p, s_p^2) )
//       = sum_d log(s_p/s_q) + (s_q^2 + (mu_q - mu_p)^2) / (2 s_p^2) - 1/2
// all inputs [B,D]; every gradient pointer nullable.
template <class F>
void gaussian_kl_forward(F* kl, const F* mu_q, const F* s_q, const F* mu_p, const F* s_p, int B, int D);
template <class F>
void gaussian_kl_backward(nd<F*> dmu_q, nd<F*> ds_q, nd<F*> dmu_p, nd<F*> ds_p, const F* dkl, const F* mu_q,
                          const F* s_q, const F* mu_p, const F* s_p, int B, int D);

// ---------------------------------------------------------------------------------------------
// discretized logistic mixture (PixelCNN++ / LMP) over NB bins per action dimension.
// values are normalised to [-1,1]; bin i has centre x_i = -1 + 2i/(NB-1), half-width 1/(NB-1).
// params [B,A,3K]: per row and action dim, K mixture logits, then K means, then K log-scales
// (log-scales are clamped below at ls_min, with zero gradient there: kLogScaleMin = -7 is
// PixelCNN++'s floor; model.log_scale_min sets it per model, docs/learning.md finding 12).
//   P_k(i) = sigmoid((x_i + hw - mu_k)/s_k) - sigmoid((x_i - hw - mu_k)/s_k) for 0 < i < NB-1,
//   edge bins integrate to -inf (i = 0) and +inf (i = NB-1); when a middle bin's mass is below
//   1e-5 the density at the centre times the bin width is used (as PixelCNN++).
//   logp[b,a] = log sum_k softmax(logits)_k P_k(target[b,a]).
// target [B,A]: bin indices in [0,NB) (throws std::out_of_range otherwise).
inline constexpr double kLogScaleMin = -7.0;
template <class F>
void logistic_mixture_forward(F* logp, const F* params, const int32_t* target, int B, int A, int K, int NB,
                              double ls_min = kLogScaleMin);
template <class F>
void logistic_mixture_backward(F* dparams, const F* dlogp, const F* params, const int32_t* target, int B, int A, int K,
                               int NB, double ls_min = kLogScaleMin);
// acting: sample a component from softmax(logits), then a logistic value, clip to [-1,1] and
// round to its bin. bins [B,A].
template <class F>
void logistic_mixture_sample(int32_t* bins, const F* params, Rng& rng, int B, int A, int K, int NB,
                             double ls_min = kLogScaleMin);
// acting: the most probable bin, where every bin (the edge bins too) counts only the mixture
// mass over its own width. Not the argmax of the discretized probabilities the loss uses: those
// give the edge bins the whole tail mass, so a wide component would put the "mode" at the range
// end (model/README.md, docs/learning.md).
template <class F>
void logistic_mixture_mode(int32_t* bins, const F* params, int B, int A, int K, int NB, double ls_min = kLogScaleMin);
// bin <-> value in [-1,1].
inline double bin_center(int i, int NB) { return -1.0 + 2.0 * i / (NB - 1); }
// nearest bin, clipped to [0, NB-1] (NaN maps to bin 0).
inline int value_to_bin(double x, int NB) {
  const double u = (x + 1.0) * 0.5 * (NB - 1) + 0.5;
  if (!(u > 0)) return 0;
  return u >= NB - 1 ? NB - 1 : static_cast<int>(u);
}

}  // namespace mcil::nn
