// multicontext LMP forward and backward (model/model.h, design in model/README.md).
#include "model/model.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "model/workspace.h"
#include "sim/action_space.h"

namespace mcil::model {

namespace {

template <class V>
void grow(V& v, size_t n) {
  if (v.size() < n) v.resize(n);
}
template <class F>
void zero(Buf<F>& v, size_t n) {
  std::fill_n(v.data(), n, F(0));
}
// in-place ReLU gradient: d *= (out > 0). out is the post-ReLU activation.
template <class F>
void relu_mask(F* d, const F* out, size_t n) {
  for (size_t i = 0; i < n; ++i)
    if (!(out[i] > F(0))) d[i] = F(0);
}

constexpr int kVisionC[3] = {32, 64, 64}, kVisionK[3] = {8, 4, 3}, kVisionStride[3] = {4, 2, 1};
constexpr int kVisionFc1 = 512, kVisionOut = 64;

}  // namespace

ActionQuantizer action_quantizer(const proto::ModelConfig& m, const float* sim_lo8, const float* sim_hi8) {
  if (m.action_coding() == "absolute") return ActionQuantizer(sim_lo8, sim_hi8, m.action_bins());
  if (m.action_coding() != "relative")
    throw std::invalid_argument("model.action_coding \"" + m.action_coding() + "\": expected relative or absolute");
  if (m.relative_range_size() != 0 && m.relative_range_size() != kActionDim)
    throw std::invalid_argument("model.relative_range has " + std::to_string(m.relative_range_size()) +
                                " values; expected 8 (or none for the defaults)");
  float r[kActionDim];
  for (int d = 0; d < kActionDim; ++d) r[d] = m.relative_range_size() ? m.relative_range(d) : kDefaultRelativeRange[d];
  return ActionQuantizer::make_relative(r, sim_lo8, sim_hi8, m.action_bins());
}

ModelDims dims_from_config(const proto::Config& cfg) {
  const auto& m = cfg.model();
  ModelDims d;
  d.pixels = m.obs() == "pixels";
  d.image_size = cfg.sim().image_size();
  d.Hm = m.mlp_hidden();
  d.Hr = m.rnn_hidden();
  d.Hq = m.posterior_hidden();
  d.P = m.plan_dim();
  d.G = m.goal_dim();
  d.E = m.token_embed_dim();
  d.Dpre = m.pretrained_dim();
  d.M = m.mixtures();
  d.NB = m.action_bins();
  d.velocity = m.velocity_input();
  if (m.policy() != "lstm" && m.policy() != "mlp")
    throw std::invalid_argument("model.policy \"" + m.policy() + "\": expected lstm or mlp");
  d.policy_mlp = m.policy() == "mlp";
  if (m.action_residual()) {
    if (m.action_coding() != "absolute")
      throw std::invalid_argument("model.action_residual needs model.action_coding absolute");
    d.residual = true;
    for (int j = 0; j < kActionDim; ++j) {
      d.res_a[j] = 2.0f / (sim::kActionHi[j] - sim::kActionLo[j]);
      d.res_b[j] = -1.0f - sim::kActionLo[j] * d.res_a[j];
    }
  }
  d.beta = m.beta();
  d.prior_plan_share = m.prior_plan_share();
  d.ls_min = m.log_scale_min();
  if (!(d.ls_min < 0) || !std::isfinite(d.ls_min))
    throw std::invalid_argument("model.log_scale_min " + std::to_string(d.ls_min) + " must be negative and finite");
  d.post_layers = m.posterior_layers();
  d.prior_layers = m.prior_layers();
  d.policy_layers = m.policy_layers();
  d.goal_layers = m.goal_layers();
  d.num_tasks = m.num_tasks();
  d.vocab = m.vocab_size() > 0 ? m.vocab_size() : cfg.lang().vocab_size();
  d.max_B = cfg.train().batch_sequences();
  d.max_T = cfg.train().window_max();
  for (const auto& ds : cfg.train().datasets()) {
    if (ds.goal() == "image" && !d.pixels)
      throw std::invalid_argument("dataset '" + ds.name() + "': goal \"image\" needs model.obs \"pixels\"");
    if (ds.goal() == "state" && d.pixels)
      throw std::invalid_argument("dataset '" + ds.name() +
                                  "': goal \"state\" needs model.obs \"state\" (use \"image\")");
    d.has_goal[static_cast<int>(goal_kind_from_string(ds.goal()))] = true;
  }
  return d;
}

template <class F>
void Workspace<F>::reserve(int B, int T, int L) {
  if (B <= capB && T <= capT && L <= capL) return;
  capB = std::max(B, capB);
  capT = std::max(T, capT);
  capL = std::max(L, capL);
  B = capB, T = capT;
  const size_t N = size_t(B) * T, NF = N + B, S = d.S();
  const size_t Hr = d.Hr, Hq = d.post_H(), P = d.P, G = d.G;
  if (d.pixels) {
    const int Sz = d.image_size;
    int h = Sz, c = 3;
    for (int i = 0; i < 3; ++i) {
      conv[i] = nn::Conv2dShape{int(NF), h, h, c, kVisionC[i], kVisionK[i], kVisionK[i], kVisionStride[i], 0};
      cwork[i].resize(conv[i]);
      grow(cout[i], conv[i].out_size());
      grow(dcout[i], conv[i].out_size());
      h = conv[i].OH();
      c = kVisionC[i];
    }
    grow(probs, NF * h * h * 64);
    grow(ssm, NF * 128);
    grow(dssm, NF * 128);
    grow(fc1, NF * kVisionFc1);
    grow(dfc1, NF * kVisionFc1);
    grow(fc2, NF * kVisionOut);
    grow(dfc2, NF * kVisionOut);
  }
  grow(s_all, NF * S);
  grow(ds_all, NF * S);
  grow(pooled, size_t(B) * d.E);
  grow(dpooled, size_t(B) * d.E);
  grow(lang_in, size_t(B) * d.Dpre);
  gacts.resize(d.goal_layers + 1);
  dgacts.resize(d.goal_layers + 1);
  for (int i = 0; i <= d.goal_layers; ++i) {
    grow(gacts[i], size_t(B) * std::max(d.Hm, d.G));
    grow(dgacts[i], size_t(B) * std::max(d.Hm, d.G));
  }
  grow(z, size_t(B) * G);
  grow(dz, size_t(B) * G);
  grow(acont, N * kActionDim);
  grow(tgt, N * kActionDim);
  grow(xpost, N * (S + kActionDim));
  grow(dxpost, N * (S + kActionDim));
  const int Lq = d.post_layers;
  pf.resize(Lq), pb.resize(Lq), pof.resize(Lq), pob.resize(Lq), dpof.resize(Lq), dpob.resize(Lq);
  pcat.resize(Lq), dpcat.resize(Lq);
  for (int l = 0; l < Lq; ++l) {
    const int C = l == 0 ? int(S) + kActionDim : 2 * d.post_H();
    pf[l].resize({B, T, C, d.post_H(), false});
    pb[l].resize({B, T, C, d.post_H(), true});
    for (auto* v : {&pof[l], &pob[l], &dpof[l], &dpob[l]}) grow(*v, N * Hq);
    grow(pcat[l], N * 2 * Hq);
    grow(dpcat[l], N * 2 * Hq);
  }
  for (auto* v : {&hnf, &hnb, &cnf, &cnb}) grow(*v, size_t(B) * Hq);
  grow(hq, size_t(B) * 2 * Hq);
  grow(dhq, size_t(B) * 2 * Hq);
  for (auto* v : {&rawq, &drawq, &rawp, &drawp}) grow(*v, size_t(B) * 2 * P);
  for (auto* v : {&muq, &sdq, &dmuq, &dsdq, &mup, &sdp, &dmup, &dsdp, &eps, &zp, &dzp}) grow(*v, size_t(B) * P);
  grow(s0, size_t(B) * S);
  grow(ds0, size_t(B) * S);
  grow(xprior, size_t(B) * (S + G));
  grow(dxprior, size_t(B) * (S + G));
  pacts.resize(d.prior_layers + 1);
  dpacts.resize(d.prior_layers + 1);
  for (int i = 0; i <= d.prior_layers; ++i) {
    grow(pacts[i], size_t(B) * std::max<size_t>(d.Hm, 2 * P));
    grow(dpacts[i], size_t(B) * std::max<size_t>(d.Hm, 2 * P));
  }
  grow(kl, size_t(B));
  grow(dkl, size_t(B));
  grow(xpol, N * (S + G + P));
  grow(dxpol, N * (S + G + P));
  const int Lp = d.policy_layers;
  pl.resize(Lp), ph.resize(Lp), dph.resize(Lp);
  for (int l = 0; l < Lp; ++l) {
    pl[l].resize({B, T, l == 0 ? int(S + G + P) : d.Hr, d.Hr, false});
    grow(ph[l], N * Hr);
    grow(dph[l], N * Hr);
  }
  const size_t MX = size_t(kActionDim) * 3 * d.M;
  if (d.policy_mlp) {
    polacts.resize(Lp + 1);
    dpolacts.resize(Lp + 1);
    for (int i = 0; i <= Lp; ++i) {
      grow(polacts[i], N * std::max<size_t>(d.Hm, MX));
      grow(dpolacts[i], N * std::max<size_t>(d.Hm, MX));
    }
  }
  grow(mix, N * MX);
  grow(dmix, N * MX);
  grow(logp, N * kActionDim);
  grow(dlogp, N * kActionDim);
  for (auto* v : {&step_out, &step_hn, &step_cn}) grow(*v, size_t(B) * Hr);
  ones.assign(B, 1);
}

template <class F>
typename ModelT<F>::Linear ModelT<F>::add_linear(const std::string& name, int in, int out) {
  Linear l;
  l.in = in, l.out = out;
  l.w = p_.add(name + ".w", {out, in}, nn::Init::fan_in(in));
  l.b = p_.add(name + ".b", {out}, nn::Init::fan_in(in));
  return l;
}

template <class F>
typename ModelT<F>::Mlp ModelT<F>::add_mlp(const std::string& name, int in, int hidden, int layers, int out) {
  Mlp m;
  for (int i = 0; i <= layers; ++i) {
    const int a = i == 0 ? in : hidden, b = i == layers ? out : hidden;
    m.layers.push_back(add_linear(name + ".fc" + std::to_string(i + 1), a, b));
  }
  return m;
}

template <class F>
typename ModelT<F>::Lstm ModelT<F>::add_lstm(const std::string& name, int C, int H) {
  Lstm l;
  l.C = C, l.H = H;
  l.w_ih = p_.add(name + ".w_ih", {4 * H, C}, nn::Init::fan_in(H));
  l.w_hh = p_.add(name + ".w_hh", {4 * H, H}, nn::Init::fan_in(H));
  l.b = p_.add(name + ".b", {4 * H}, nn::Init::fan_in(H));
  return l;
}

template <class F>
ModelT<F>::ModelT(const ModelDims& d, uint64_t seed) : d_(d) {
  const int S = d.S();
  if (d.pixels) {
    const int o3 = (((d.image_size - 8) / 4 + 1 - 4) / 2 + 1) - 2;
    if (d.image_size < 36 || o3 < 1)
      throw std::invalid_argument("image_size " + std::to_string(d.image_size) +
                                  " is too small for the vision network (needs >= 36)");
  }
  if (d.vocab <= 0 && d.has_goal[int(GoalKind::kLangScratch)])
    throw std::invalid_argument("a lang_scratch encoder needs a positive vocabulary size");
  norm_mean_ = p_.add("norm.mean", {d.norm_dim()}, nn::Init::zeros());
  norm_std_ = p_.add("norm.std", {d.norm_dim()}, nn::Init::constant(1.0));
  if (d.pixels) {
    int c = 3;
    for (int i = 0; i < 3; ++i) {
      const int k = kVisionK[i], oc = kVisionC[i], fan = c * k * k;
      conv_[i].in = c, conv_[i].out = oc;
      conv_[i].w = p_.add("vision.conv" + std::to_string(i + 1) + ".w", {oc, k, k, c}, nn::Init::fan_in(fan));
      conv_[i].b = p_.add("vision.conv" + std::to_string(i + 1) + ".b", {oc}, nn::Init::fan_in(fan));
      c = oc;
    }
    vfc1_ = add_linear("vision.fc1", 128, kVisionFc1);
    vfc2_ = add_linear("vision.fc2", kVisionFc1, kVisionOut);
  }
  if (d.has_goal[int(GoalKind::kObs)]) goal_obs_ = add_mlp("goal_obs", S, d.Hm, d.goal_layers, d.G);
  if (d.has_goal[int(GoalKind::kLangScratch)]) {
    tok_embed_ = p_.add("goal_lang.embed", {d.vocab, d.E}, nn::Init::normal(1.0));
    goal_lang_ = add_mlp("goal_lang", d.E, d.Hm, d.goal_layers, d.G);
  }
  if (d.has_goal[int(GoalKind::kLangPretrained)]) goal_pre_ = add_mlp("goal_pre", d.Dpre, d.Hm, d.goal_layers, d.G);
  if (d.has_goal[int(GoalKind::kTaskId)])
    task_embed_ = p_.add("goal_task.embed", {d.num_tasks, d.G}, nn::Init::normal(1.0));
  for (int l = 0; l < d.post_layers; ++l) {
    const int C = l == 0 ? S + kActionDim : 2 * d.post_H();
    post_f_.push_back(add_lstm("posterior.l" + std::to_string(l) + ".fwd", C, d.post_H()));
    post_b_.push_back(add_lstm("posterior.l" + std::to_string(l) + ".bwd", C, d.post_H()));
  }
  post_out_ = add_linear("posterior.out", 2 * d.post_H(), 2 * d.P);
  prior_ = add_mlp("prior", S + d.G, d.Hm, d.prior_layers, 2 * d.P);
  if (d.policy_mlp) {
    policy_mlp_ = add_mlp("policy", S + d.G + d.P, d.Hm, d.policy_layers, kActionDim * 3 * d.M);
  } else {
    for (int l = 0; l < d.policy_layers; ++l)
      policy_.push_back(add_lstm("policy.l" + std::to_string(l), l == 0 ? S + d.G + d.P : d.Hr, d.Hr));
    policy_out_ = add_linear("policy.out", d.Hr, kActionDim * 3 * d.M);
  }
  p_.allocate();
  p_.init(seed);
  train_ws_ = std::make_unique<Workspace<F>>(d_);
}

template <class F>
ModelT<F>::~ModelT() = default;

template <class F>
BatchShape ModelT<F>::batch_shape() const {
  BatchShape s;
  s.pixel_obs = d_.pixels;
  s.image_size = d_.image_size;
  s.action_bins = d_.NB;
  s.vocab = d_.vocab;
  s.pretrained_dim = d_.Dpre;
  s.num_tasks = d_.num_tasks;
  s.max_T = 1 << 20;
  s.max_B = 1 << 20;
  s.max_L = 1 << 20;
  return s;
}

template <class F>
void ModelT<F>::set_normalization(const float* mean, const float* std) {
  const int n = d_.norm_dim();
  for (int i = 0; i < n; ++i) {
    if (!(std[i] > 0) || !std::isfinite(std[i]) || !std::isfinite(mean[i]))
      throw std::invalid_argument("normalization: std[" + std::to_string(i) + "] = " + std::to_string(std[i]) +
                                  " (mean " + std::to_string(mean[i]) + ") must be positive and finite");
    p_.value(norm_mean_)[i] = F(mean[i]);
    p_.value(norm_std_)[i] = F(std[i]);
  }
}

template <class F>
bool ModelT<F>::is_frozen(int id) const {
  return id == norm_mean_ || id == norm_std_;
}

// ---- MLP ------------------------------------------------------------------------------------

template <class F>
const F* ModelT<F>::mlp_forward(const Mlp& m, std::vector<Buf<F>>& acts, const F* x, int B) const {
  const F* in = x;
  for (size_t i = 0; i < m.layers.size(); ++i) {
    const Linear& L = m.layers[i];
    F* out = acts[i].data();
    nn::linear_forward(out, in, p_.value(L.w), p_.value(L.b), B, L.in, L.out);
    if (i + 1 < m.layers.size()) nn::relu_forward(out, out, size_t(B) * L.out);
    in = out;
  }
  return in;
}

template <class F>
void ModelT<F>::mlp_backward(const Mlp& m, std::vector<Buf<F>>& acts, std::vector<Buf<F>>& dacts, const F* x,
                             const F* dout, F* dx, int B) {
  const int n = int(m.layers.size());
  const F* d = dout;
  for (int i = n - 1; i >= 0; --i) {
    const Linear& L = m.layers[i];
    F* dinp = nullptr;
    if (i > 0) {
      dinp = dacts[i - 1].data();
      std::fill_n(dinp, size_t(B) * L.in, F(0));
    } else {
      dinp = dx;
    }
    nn::linear_backward<F>(dinp, p_.grad(L.w), p_.grad(L.b), d, i > 0 ? acts[i - 1].data() : x, p_.value(L.w), B, L.in,
                           L.out);
    if (i > 0) relu_mask(dinp, acts[i - 1].data(), size_t(B) * L.in);
    d = dinp;
  }
}

// ---- perception -----------------------------------------------------------------------------

template <class F>
void ModelT<F>::vision_forward(Workspace<F>& w, int n, const uint8_t* pixels, const uint8_t* goal_pixels,
                               int n_goal) const {
  const int NF = n + n_goal;
  const F scale = F(1.0 / 255.0);
  // conv1 reads the uint8 frames directly: window frames into rows 0..n, goal frames after them
  nn::Conv2dShape s0 = w.conv[0];
  const size_t out0 = size_t(s0.OH()) * s0.OW() * s0.OC;
  s0.B = n;
  if (n > 0)
    nn::conv2d_forward_u8(w.cout[0].data(), w.cwork[0], pixels, scale, p_.value(conv_[0].w), p_.value(conv_[0].b), s0);
  s0.B = n_goal;
  if (n_goal > 0)
    nn::conv2d_forward_u8(w.cout[0].data() + size_t(n) * out0, w.cwork[0], goal_pixels, scale, p_.value(conv_[0].w),
                          p_.value(conv_[0].b), s0);
  nn::relu_forward(w.cout[0].data(), w.cout[0].data(), size_t(NF) * out0);
  for (int i = 1; i < 3; ++i) {
    nn::Conv2dShape s = w.conv[i];
    s.B = NF;
    nn::conv2d_forward(w.cout[i].data(), w.cwork[i], w.cout[i - 1].data(), p_.value(conv_[i].w), p_.value(conv_[i].b),
                       s);
    nn::relu_forward(w.cout[i].data(), w.cout[i].data(), s.out_size());
  }
  const F* in = w.cout[2].data();
  const int h = w.conv[2].OH();
  nn::spatial_softmax_forward(w.ssm.data(), w.probs.data(), in, NF, h, h, 64);
  nn::linear_forward(w.fc1.data(), w.ssm.data(), p_.value(vfc1_.w), p_.value(vfc1_.b), NF, 128, kVisionFc1);
  nn::relu_forward(w.fc1.data(), w.fc1.data(), size_t(NF) * kVisionFc1);
  nn::linear_forward(w.fc2.data(), w.fc1.data(), p_.value(vfc2_.w), p_.value(vfc2_.b), NF, kVisionFc1, kVisionOut);
}

template <class F>
void ModelT<F>::vision_backward(Workspace<F>& w, const uint8_t* pixels, const uint8_t* goal_pixels, int n, int n_goal) {
  const int S = d_.S(), NF = n + n_goal;
  for (int i = 0; i < NF; ++i)
    std::copy_n(w.ds_all.data() + size_t(i) * S, kVisionOut, w.dfc2.data() + size_t(i) * kVisionOut);
  zero(w.dfc1, size_t(NF) * kVisionFc1);
  nn::linear_backward<F>(w.dfc1.data(), p_.grad(vfc2_.w), p_.grad(vfc2_.b), w.dfc2.data(), w.fc1.data(),
                         p_.value(vfc2_.w), NF, kVisionFc1, kVisionOut);
  relu_mask(w.dfc1.data(), w.fc1.data(), size_t(NF) * kVisionFc1);
  zero(w.dssm, size_t(NF) * 128);
  nn::linear_backward<F>(w.dssm.data(), p_.grad(vfc1_.w), p_.grad(vfc1_.b), w.dfc1.data(), w.ssm.data(),
                         p_.value(vfc1_.w), NF, 128, kVisionFc1);
  const int h = w.conv[2].OH();
  nn::Conv2dShape s2 = w.conv[2];
  s2.B = NF;
  zero(w.dcout[2], s2.out_size());
  nn::spatial_softmax_backward(w.dcout[2].data(), w.dssm.data(), w.probs.data(), NF, h, h, 64);
  for (int i = 2; i >= 1; --i) {
    nn::Conv2dShape s = w.conv[i];
    s.B = NF;
    relu_mask(w.dcout[i].data(), w.cout[i].data(), s.out_size());
    nn::Conv2dShape sp = w.conv[i - 1];
    sp.B = NF;
    F* dinp = w.dcout[i - 1].data();
    std::fill_n(dinp, sp.out_size(), F(0));
    nn::conv2d_backward<F>(dinp, p_.grad(conv_[i].w), p_.grad(conv_[i].b), w.cwork[i], w.dcout[i].data(),
                           w.cout[i - 1].data(), p_.value(conv_[i].w), s);
  }
  nn::Conv2dShape s0 = w.conv[0];
  const size_t out0 = size_t(s0.OH()) * s0.OW() * s0.OC;
  relu_mask(w.dcout[0].data(), w.cout[0].data(), size_t(NF) * out0);
  const F scale = F(1.0 / 255.0);
  s0.B = n;
  if (n > 0)
    nn::conv2d_backward_u8(p_.grad(conv_[0].w), p_.grad(conv_[0].b), w.cwork[0], w.dcout[0].data(), pixels, scale, s0);
  s0.B = n_goal;
  if (n_goal > 0)
    nn::conv2d_backward_u8(p_.grad(conv_[0].w), p_.grad(conv_[0].b), w.cwork[0], w.dcout[0].data() + size_t(n) * out0,
                           goal_pixels, scale, s0);
}

template <class F>
void ModelT<F>::perceive(Workspace<F>& w, int n, const float* states, const uint8_t* pixels, const float* proprio,
                         F* out) const {
  w.reserve(std::max(1, (n + 1) / 2), 1, 1);  // NF = 2B >= n frames
  const int S = d_.S(), nd = d_.norm_dim();
  const F* mean = p_.value(norm_mean_);
  const F* sd = p_.value(norm_std_);
  if (!d_.pixels) {
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < nd; ++j) out[i * S + j] = (F(states[i * nd + j]) - mean[j]) / sd[j];
      set_velocity(out + size_t(i) * S, states + size_t(i) * nd, nullptr);  // the caller knows the previous pose
    }
    return;
  }
  vision_forward(w, n, pixels, nullptr, 0);
  for (int i = 0; i < n; ++i) {
    std::copy_n(w.fc2.data() + size_t(i) * kVisionOut, kVisionOut, out + size_t(i) * S);
    for (int j = 0; j < nd; ++j) out[i * S + kVisionOut + j] = (F(proprio[i * nd + j]) - mean[j]) / sd[j];
    set_velocity(out + size_t(i) * S, proprio + size_t(i) * nd, nullptr);
  }
}

// ---- goal encoders --------------------------------------------------------------------------

template <class F>
void ModelT<F>::encode_goal(Workspace<F>& w, const Batch& b, const F* sg, F* z) const {
  const int B = b.B;
  const F* out = nullptr;
  switch (b.goal) {
    case GoalKind::kObs:
      if (goal_obs_.layers.empty()) throw std::invalid_argument("this model has no obs goal encoder");
      out = mlp_forward(goal_obs_, w.gacts, sg, B);
      break;
    case GoalKind::kLangScratch:
      if (tok_embed_ < 0) throw std::invalid_argument("this model has no lang_scratch goal encoder");
      nn::embedding_mean_forward(w.pooled.data(), b.tokens.data(), b.token_lengths.data(), p_.value(tok_embed_), B, b.L,
                                 d_.vocab, d_.E);
      out = mlp_forward(goal_lang_, w.gacts, w.pooled.data(), B);
      break;
    case GoalKind::kLangPretrained:
      if (goal_pre_.layers.empty()) throw std::invalid_argument("this model has no lang_pretrained goal encoder");
      for (size_t i = 0; i < size_t(B) * d_.Dpre; ++i) w.lang_in[i] = F(b.lang_embed[i]);
      out = mlp_forward(goal_pre_, w.gacts, w.lang_in.data(), B);
      break;
    case GoalKind::kTaskId:
      if (task_embed_ < 0) throw std::invalid_argument("this model has no task_id goal encoder");
      // a one-hot task lookup is an embedding mean over one token
      nn::embedding_mean_forward(z, b.task_ids.data(), w.ones.data(), p_.value(task_embed_), B, 1, d_.num_tasks, d_.G);
      return;
  }
  std::copy_n(out, size_t(B) * d_.G, z);
}

template <class F>
void ModelT<F>::prior(Workspace<F>& w, int B, const F* s0, const F* z, F* mu, F* sigma) const {
  const int S = d_.S();
  nn::concat_forward<F>(w.xprior.data(), {{s0, S}, {z, d_.G}}, B);
  const F* raw = mlp_forward(prior_, w.pacts, w.xprior.data(), B);
  nn::gaussian_params_forward(mu, sigma, raw, B, d_.P);
}

template <class F>
void ModelT<F>::policy_step(Workspace<F>& w, int B, const F* x, F* h, F* c, F* mix) const {
  if (d_.policy_mlp) {
    w.reserve(B, 1, 1);
    std::copy_n(mlp_forward(policy_mlp_, w.polacts, x, B), size_t(B) * kActionDim * 3 * d_.M, mix);
    return;
  }
  const int H = d_.Hr;
  const F* in = x;
  for (int l = 0; l < d_.policy_layers; ++l) {
    const Lstm& L = policy_[l];
    const nn::LstmDims dims{B, 1, L.C, H, false};
    w.pl[l].resize(dims);
    F* hl = h + size_t(l) * B * H;
    F* cl = c + size_t(l) * B * H;
    nn::lstm_forward<F>(w.step_out.data(), w.step_hn.data(), w.step_cn.data(), w.pl[l], in, nullptr, hl, cl,
                        p_.value(L.w_ih), p_.value(L.w_hh), p_.value(L.b), dims);
    std::copy_n(w.step_hn.data(), size_t(B) * H, hl);
    std::copy_n(w.step_cn.data(), size_t(B) * H, cl);
    in = hl;
  }
  nn::linear_forward(mix, in, p_.value(policy_out_.w), p_.value(policy_out_.b), B, H, policy_out_.out);
}

template <class F>
void ModelT<F>::add_residual(F* mix, const float* pose, size_t pose_stride, int N) const {
  if (!d_.residual) return;
  const int M = d_.M, MX = kActionDim * 3 * M;
  for (int i = 0; i < N; ++i) {
    const float* p = pose + size_t(i) * pose_stride;
    for (int a = 0; a < kActionDim; ++a) {
      const F v = std::clamp(F(d_.res_a[a]) * F(p[a]) + F(d_.res_b[a]), F(-1), F(1));
      F* mu = mix + size_t(i) * MX + size_t(a) * 3 * M + M;
      for (int k = 0; k < M; ++k) mu[k] += v;
    }
  }
}

template <class F>
void ModelT<F>::set_velocity(F* s_row, const float* pose, const float* prev_pose) const {
  if (!d_.velocity) return;
  constexpr float kVelocityGain = 10.0f;  // a 3-step move of ~0.1-0.5 std is O(1) after the gain
  const F* sd = p_.value(norm_std_);
  F* v = s_row + d_.S_base();  // the pose is the first 8 normalized floats (state or proprio)
  for (int j = 0; j < kProprioDim; ++j)
    v[j] = prev_pose ? F(kVelocityGain) * (F(pose[j]) - F(prev_pose[j])) / sd[j] : F(0);
}

template <class F>
void ModelT<F>::posterior(Workspace<F>& w, int B, int T, const int32_t* lens, const F* s, const F* acont) const {
  const int N = B * T, S = d_.S(), P = d_.P, Hq = d_.post_H(), A = kActionDim;
  nn::concat_forward<F>(w.xpost.data(), {{s, S}, {acont, A}}, N);
  const int Lq = d_.post_layers;
  for (int l = 0; l < Lq; ++l) {
    const bool last = l == Lq - 1;
    const F* in = l == 0 ? w.xpost.data() : w.pcat[l - 1].data();
    const Lstm &Lf = post_f_[l], &Lb = post_b_[l];
    const nn::LstmDims df{B, T, Lf.C, Hq, false}, db{B, T, Lb.C, Hq, true};
    w.pf[l].resize(df);
    w.pb[l].resize(db);
    nn::lstm_forward<F>(w.pof[l].data(), last ? w.hnf.data() : nullptr, nullptr, w.pf[l], in, lens, (const F*)nullptr,
                        (const F*)nullptr, p_.value(Lf.w_ih), p_.value(Lf.w_hh), p_.value(Lf.b), df);
    nn::lstm_forward<F>(w.pob[l].data(), last ? w.hnb.data() : nullptr, nullptr, w.pb[l], in, lens, (const F*)nullptr,
                        (const F*)nullptr, p_.value(Lb.w_ih), p_.value(Lb.w_hh), p_.value(Lb.b), db);
    if (!last) nn::concat_forward<F>(w.pcat[l].data(), {{w.pof[l].data(), Hq}, {w.pob[l].data(), Hq}}, N);
  }
  // forward state after the last valid step, backward state after step 0
  nn::concat_forward<F>(w.hq.data(), {{w.hnf.data(), Hq}, {w.hnb.data(), Hq}}, B);
  nn::linear_forward(w.rawq.data(), w.hq.data(), p_.value(post_out_.w), p_.value(post_out_.b), B, 2 * Hq, 2 * P);
  nn::gaussian_params_forward(w.muq.data(), w.sdq.data(), w.rawq.data(), B, P);
}

// ---- one dataset's LMP loss -----------------------------------------------------------------

template <class F>
double ModelT<F>::dataset_forward_backward(Workspace<F>& w, const Batch& b, const F* eps, double scale, bool grad,
                                           LossTerms* terms) {
  const int B = b.B, T = b.T, S = d_.S(), G = d_.G, P = d_.P, Hr = d_.Hr, Hq = d_.post_H(), A = kActionDim, M = d_.M,
            NB = d_.NB;
  const int N = B * T;
  const bool obs_goal = b.goal == GoalKind::kObs;
  const int NF = N + (obs_goal ? B : 0);
  const int32_t* lens = b.lengths.data();
  w.reserve(B, T, b.L);

  // perception of the window frames, then the goal frames: s_all [NF,S]
  const F* mean = p_.value(norm_mean_);
  const F* sd = p_.value(norm_std_);
  const int nd = d_.norm_dim();
  if (!d_.pixels) {
    for (int i = 0; i < N; ++i)
      for (int j = 0; j < nd; ++j) w.s_all[size_t(i) * S + j] = (F(b.states[size_t(i) * nd + j]) - mean[j]) / sd[j];
    if (obs_goal)
      for (int i = 0; i < B; ++i)
        for (int j = 0; j < nd; ++j)
          w.s_all[size_t(N + i) * S + j] = (F(b.goal_states[size_t(i) * nd + j]) - mean[j]) / sd[j];
  } else {
    vision_forward(w, N, b.pixels.data(), obs_goal ? b.goal_pixels.data() : nullptr, NF - N);
    for (int i = 0; i < NF; ++i) {
      const float* pr = i < N ? &b.proprio[size_t(i) * nd] : &b.goal_proprio[size_t(i - N) * nd];
      std::copy_n(w.fc2.data() + size_t(i) * kVisionOut, kVisionOut, w.s_all.data() + size_t(i) * S);
      for (int j = 0; j < nd; ++j) w.s_all[size_t(i) * S + kVisionOut + j] = (F(pr[j]) - mean[j]) / sd[j];
    }
  }
  if (d_.velocity) {
    // pose velocity between consecutive steps of a window (0 at its first step and for goals)
    const float* pose = d_.pixels ? b.proprio.data() : b.states.data();
    const size_t ps = d_.pixels ? kProprioDim : kStateDim;
    for (int bb = 0; bb < B; ++bb)
      for (int t = 0; t < T; ++t) {
        const size_t i = size_t(bb) * T + t;
        set_velocity(w.s_all.data() + i * S, pose + i * ps, t > 0 ? pose + (i - 1) * ps : nullptr);
      }
    if (obs_goal)
      for (int i = 0; i < B; ++i) set_velocity(w.s_all.data() + size_t(N + i) * S, pose, nullptr);
  }
  const F* s = w.s_all.data();
  const F* sg = w.s_all.data() + size_t(N) * S;

  encode_goal(w, b, sg, w.z.data());

  // actions: targets (0 at padding, where they are never scored) and values in [-1,1]
  int frames = 0;
  for (int bb = 0; bb < B; ++bb) {
    frames += lens[bb];
    for (int t = 0; t < T; ++t) {
      const size_t r = (size_t(bb) * T + t) * A;
      for (int a = 0; a < A; ++a) {
        const int32_t k = t < lens[bb] ? b.actions[r + a] : 0;
        w.tgt[r + a] = k;
        w.acont[r + a] = t < lens[bb] ? F(nn::bin_center(k, NB)) : F(0);
      }
    }
  }

  posterior(w, B, T, lens, s, w.acont.data());

  // prior p(z_p | s_0, z)
  for (int bb = 0; bb < B; ++bb) std::copy_n(s + size_t(bb) * T * S, S, w.s0.data() + size_t(bb) * S);
  prior(w, B, w.s0.data(), w.z.data(), w.mup.data(), w.sdp.data());
  const F* rawp = w.pacts[d_.prior_layers].data();

  // the plan: rows [0, B - kp) from the posterior, the last kp from the prior (model.prior_plan_share)
  std::copy_n(eps, size_t(B) * P, w.eps.data());
  const int kp = plan_from_prior_ && !grad ? B : d_.prior_plan_rows(B);
  const size_t nq = size_t(B - kp) * P, np = size_t(kp) * P;
  nn::gaussian_sample_forward(w.zp.data(), w.muq.data(), w.sdq.data(), w.eps.data(), nq);
  nn::gaussian_sample_forward(w.zp.data() + nq, w.mup.data() + nq, w.sdp.data() + nq, w.eps.data() + nq, np);
  nn::gaussian_kl_forward(w.kl.data(), w.muq.data(), w.sdq.data(), w.mup.data(), w.sdp.data(), B, P);
  double kl = 0;
  for (int bb = 0; bb < B; ++bb) kl += double(w.kl[bb]);
  kl /= B;

  // policy p(a_t | s_t, z, z_p)
  nn::concat_forward<F>(w.xpol.data(), {{s, S, 1}, {w.z.data(), G, T}, {w.zp.data(), P, T}}, N);
  const int Lp = d_.policy_layers;
  const int MX = A * 3 * M;
  if (d_.policy_mlp) {
    // every frame on its own (padding frames too: their targets are never scored)
    std::copy_n(mlp_forward(policy_mlp_, w.polacts, w.xpol.data(), N), size_t(N) * MX, w.mix.data());
  } else {
    for (int l = 0; l < Lp; ++l) {
      const Lstm& L = policy_[l];
      const nn::LstmDims dims{B, T, L.C, Hr, false};
      w.pl[l].resize(dims);
      nn::lstm_forward<F>(w.ph[l].data(), (F*)nullptr, (F*)nullptr, w.pl[l],
                          l == 0 ? w.xpol.data() : w.ph[l - 1].data(), lens, (const F*)nullptr, (const F*)nullptr,
                          p_.value(L.w_ih), p_.value(L.w_hh), p_.value(L.b), dims);
    }
    nn::linear_forward(w.mix.data(), w.ph[Lp - 1].data(), p_.value(policy_out_.w), p_.value(policy_out_.b), N, Hr, MX);
  }
  // the residual mean is a constant shift of the means: the backward below needs nothing more
  if (d_.pixels)
    add_residual(w.mix.data(), b.proprio.data(), kProprioDim, N);
  else
    add_residual(w.mix.data(), b.states.data(), kStateDim, N);
  nn::logistic_mixture_forward(w.logp.data(), w.mix.data(), w.tgt.data(), N, A, M, NB, d_.ls_min);
  double nll = 0;
  for (int bb = 0; bb < B; ++bb)
    for (int t = 0; t < lens[bb]; ++t)
      for (int a = 0; a < A; ++a) nll -= double(w.logp[(size_t(bb) * T + t) * A + a]);
  nll /= frames;

  if (terms) {
    terms->nll = nll;
    terms->kl = kl;
    terms->loss = nll + d_.beta * kl;
    terms->frames = frames;
  }
  const double loss = nll + d_.beta * kl;
  if (!grad) return loss;

  // ---- backward (every gradient scaled by `scale` = 1/K) ----
  if (d_.pixels) zero(w.ds_all, size_t(NF) * S);
  F* ds = d_.pixels ? w.ds_all.data() : nullptr;
  zero(w.dz, size_t(B) * G);
  zero(w.dzp, size_t(B) * P);

  const F dn = F(-scale / frames);
  for (int bb = 0; bb < B; ++bb)
    for (int t = 0; t < T; ++t)
      for (int a = 0; a < A; ++a) w.dlogp[(size_t(bb) * T + t) * A + a] = t < lens[bb] ? dn : F(0);
  zero(w.dmix, size_t(N) * MX);
  nn::logistic_mixture_backward(w.dmix.data(), w.dlogp.data(), w.mix.data(), w.tgt.data(), N, A, M, NB, d_.ls_min);
  if (d_.policy_mlp) {
    // padding frames went through the MLP too: whatever their mixture, they pass back nothing
    for (int bb = 0; bb < B; ++bb)
      std::fill(w.dmix.begin() + (size_t(bb) * T + lens[bb]) * MX, w.dmix.begin() + size_t(bb + 1) * T * MX, F(0));
    zero(w.dxpol, size_t(N) * (S + G + P));
    mlp_backward(policy_mlp_, w.polacts, w.dpolacts, w.xpol.data(), w.dmix.data(), w.dxpol.data(), N);
  } else {
    zero(w.dph[Lp - 1], size_t(N) * Hr);
    nn::linear_backward<F>(w.dph[Lp - 1].data(), p_.grad(policy_out_.w), p_.grad(policy_out_.b), w.dmix.data(),
                           w.ph[Lp - 1].data(), p_.value(policy_out_.w), N, Hr, MX);
    for (int l = Lp - 1; l >= 0; --l) {
      const Lstm& L = policy_[l];
      const nn::LstmDims dims{B, T, L.C, Hr, false};
      F* dx = l > 0 ? w.dph[l - 1].data() : w.dxpol.data();
      std::fill_n(dx, size_t(N) * L.C, F(0));
      nn::lstm_backward<F>(dx, (F*)nullptr, (F*)nullptr, p_.grad(L.w_ih), p_.grad(L.w_hh), p_.grad(L.b), w.pl[l],
                           w.dph[l].data(), (const F*)nullptr, (const F*)nullptr,
                           l == 0 ? w.xpol.data() : w.ph[l - 1].data(), lens, p_.value(L.w_ih), p_.value(L.w_hh), dims);
    }
  }
  nn::concat_backward<F>({{ds, S, 1}, {w.dz.data(), G, T}, {w.dzp.data(), P, T}}, w.dxpol.data(), N);

  // plan sample and KL
  zero(w.dmuq, size_t(B) * P);
  zero(w.dsdq, size_t(B) * P);
  zero(w.dmup, size_t(B) * P);
  zero(w.dsdp, size_t(B) * P);
  nn::gaussian_sample_backward(w.dmuq.data(), w.dsdq.data(), w.dzp.data(), w.eps.data(), nq);
  nn::gaussian_sample_backward(w.dmup.data() + nq, w.dsdp.data() + nq, w.dzp.data() + nq, w.eps.data() + nq, np);
  for (int bb = 0; bb < B; ++bb) w.dkl[bb] = F(scale * d_.beta / B);
  nn::gaussian_kl_backward(w.dmuq.data(), w.dsdq.data(), w.dmup.data(), w.dsdp.data(), w.dkl.data(), w.muq.data(),
                           w.sdq.data(), w.mup.data(), w.sdp.data(), B, P);

  // posterior
  zero(w.drawq, size_t(B) * 2 * P);
  nn::gaussian_params_backward(w.drawq.data(), w.dmuq.data(), w.dsdq.data(), w.rawq.data(), B, P);
  zero(w.dhq, size_t(B) * 2 * Hq);
  nn::linear_backward<F>(w.dhq.data(), p_.grad(post_out_.w), p_.grad(post_out_.b), w.drawq.data(), w.hq.data(),
                         p_.value(post_out_.w), B, 2 * Hq, 2 * P);
  F* dhnf = w.hnf.data();  // the forward values are no longer needed: reuse as gradients
  F* dhnb = w.hnb.data();
  zero(w.hnf, size_t(B) * Hq);
  zero(w.hnb, size_t(B) * Hq);
  nn::concat_backward<F>({{dhnf, Hq}, {dhnb, Hq}}, w.dhq.data(), B);
  const int Lq = d_.post_layers;
  for (int l = Lq - 1; l >= 0; --l) {
    const bool last = l == Lq - 1;
    const Lstm &Lf = post_f_[l], &Lb = post_b_[l];
    const nn::LstmDims df{B, T, Lf.C, Hq, false}, db{B, T, Lb.C, Hq, true};
    const F* in = l == 0 ? w.xpost.data() : w.pcat[l - 1].data();
    F* dx = nullptr;
    if (l > 0) {
      dx = w.dpcat[l - 1].data();
      std::fill_n(dx, size_t(N) * 2 * Hq, F(0));
    } else if (d_.pixels) {
      dx = w.dxpost.data();
      std::fill_n(dx, size_t(N) * (S + A), F(0));
    }
    nn::lstm_backward<F>(dx, (F*)nullptr, (F*)nullptr, p_.grad(Lf.w_ih), p_.grad(Lf.w_hh), p_.grad(Lf.b), w.pf[l],
                         last ? (const F*)nullptr : w.dpof[l].data(), last ? dhnf : (const F*)nullptr,
                         (const F*)nullptr, in, lens, p_.value(Lf.w_ih), p_.value(Lf.w_hh), df);
    nn::lstm_backward<F>(dx, (F*)nullptr, (F*)nullptr, p_.grad(Lb.w_ih), p_.grad(Lb.w_hh), p_.grad(Lb.b), w.pb[l],
                         last ? (const F*)nullptr : w.dpob[l].data(), last ? dhnb : (const F*)nullptr,
                         (const F*)nullptr, in, lens, p_.value(Lb.w_ih), p_.value(Lb.w_hh), db);
    if (l > 0) {
      zero(w.dpof[l - 1], size_t(N) * Hq);
      zero(w.dpob[l - 1], size_t(N) * Hq);
      nn::concat_backward<F>({{w.dpof[l - 1].data(), Hq}, {w.dpob[l - 1].data(), Hq}}, w.dpcat[l - 1].data(), N);
    }
  }
  if (d_.pixels) nn::concat_backward<F>({{ds, S}, {(F*)nullptr, A}}, w.dxpost.data(), N);

  // prior
  zero(w.drawp, size_t(B) * 2 * P);
  nn::gaussian_params_backward(w.drawp.data(), w.dmup.data(), w.dsdp.data(), rawp, B, P);
  zero(w.dxprior, size_t(B) * (S + G));
  mlp_backward(prior_, w.pacts, w.dpacts, w.xprior.data(), w.drawp.data(), w.dxprior.data(), B);
  if (d_.pixels) zero(w.ds0, size_t(B) * S);
  nn::concat_backward<F>({{d_.pixels ? w.ds0.data() : (F*)nullptr, S}, {w.dz.data(), G}}, w.dxprior.data(), B);
  if (d_.pixels)
    for (int bb = 0; bb < B; ++bb)
      for (int j = 0; j < S; ++j) w.ds_all[size_t(bb) * T * S + j] += w.ds0[size_t(bb) * S + j];

  // goal encoder
  switch (b.goal) {
    case GoalKind::kObs:
      mlp_backward(goal_obs_, w.gacts, w.dgacts, sg, w.dz.data(), d_.pixels ? w.ds_all.data() + size_t(N) * S : nullptr,
                   B);
      break;
    case GoalKind::kLangScratch:
      zero(w.dpooled, size_t(B) * d_.E);
      mlp_backward(goal_lang_, w.gacts, w.dgacts, w.pooled.data(), w.dz.data(), w.dpooled.data(), B);
      nn::embedding_mean_backward(p_.grad(tok_embed_), w.dpooled.data(), b.tokens.data(), b.token_lengths.data(), B,
                                  b.L, d_.vocab, d_.E);
      break;
    case GoalKind::kLangPretrained:
      mlp_backward(goal_pre_, w.gacts, w.dgacts, w.lang_in.data(), w.dz.data(), nullptr, B);
      break;
    case GoalKind::kTaskId:
      nn::embedding_mean_backward(p_.grad(task_embed_), w.dz.data(), b.task_ids.data(), w.ones.data(), B, 1,
                                  d_.num_tasks, G);
      break;
  }
  if (d_.pixels) vision_backward(w, b.pixels.data(), obs_goal ? b.goal_pixels.data() : nullptr, N, NF - N);
  return loss;
}

template <class F>
double ModelT<F>::plan_loss(const Batch& b, bool from_prior, LossTerms* terms) {
  const std::vector<F> zeros(size_t(b.B) * d_.P, F(0));
  const F* eps[1] = {zeros.data()};
  const Batch* bp[1] = {&b};
  plan_from_prior_ = from_prior;
  double loss;
  try {
    loss = loss_and_grad_eps(bp, 1, eps, terms, false);
  } catch (...) {
    plan_from_prior_ = false;
    throw;
  }
  plan_from_prior_ = false;
  return loss;
}

template <class F>
double ModelT<F>::loss_and_grad_eps(const Batch* const* batches, int K, const F* const* eps, LossTerms* terms,
                                    bool grad) {
  if (K <= 0) throw std::invalid_argument("the MCIL loss needs at least one dataset batch");
  const BatchShape shape = batch_shape();
  for (int k = 0; k < K; ++k) {
    try {
      check_batch(*batches[k], shape);
    } catch (const BatchError& e) {
      throw BatchError("dataset batch " + std::to_string(k) + ": " + e.what());
    }
    if (!d_.has_goal[int(batches[k]->goal)])
      throw BatchError("dataset batch " + std::to_string(k) + ": goal '" + goal_kind_name(batches[k]->goal) +
                       "' has no encoder in this model (add a dataset with that goal to train.datasets)");
  }
  if (grad) p_.zero_grad();
  double total = 0;
  for (int k = 0; k < K; ++k)
    total += dataset_forward_backward(*train_ws_, *batches[k], eps[k], 1.0 / K, grad, terms ? &terms[k] : nullptr);
  return total / K;
}

template <class F>
double ModelT<F>::loss_and_grad(const Batch* const* batches, int K, nn::Rng& rng, LossTerms* terms) {
  // one noise buffer per dataset, grown only when a batch is larger than before
  auto& noise = train_ws_->noise;
  auto& ptrs = train_ws_->noise_ptrs;
  if (int(noise.size()) < K) noise.resize(K);
  ptrs.resize(K);
  for (int k = 0; k < K; ++k) {
    const size_t n = size_t(batches[k]->B) * d_.P;
    grow(noise[k], n);
    rng.fill_normal(noise[k].data(), n);
    ptrs[k] = noise[k].data();
  }
  return loss_and_grad_eps(batches, K, ptrs.data(), terms, true);
}

template class ModelT<float>;
template class ModelT<double>;
template struct Workspace<float>;
template struct Workspace<double>;

}  // namespace mcil::model
