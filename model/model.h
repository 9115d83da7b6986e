// multicontext Latent Motor Plans (model/README.md): perception, goal encoders, posterior,
// prior and policy, and the MCIL loss over one batch per context dataset.
//
// ModelT<F> is the immutable part (dimensions, parameter registry with ONE value and ONE
// gradient buffer); every activation lives in a Workspace, so a trainer owns one workspace and
// each acting Policy its own, all sharing one model (as MuJoCo's mjModel / mjData).
// F = float for training, double for finite-difference checks.
//
// legend: B sequences, T padded steps, N = B*T frames, S perception width (19 state or
// 64+8 pixels), G latent goal, P plan, Hm MLP width, Hr LSTM width, A = 8 action dims,
// M mixture components, NB bins, L tokens, E token embedding width.
#pragma once
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "model/batch.h"
#include "nn/layers.h"
#include "nn/params.h"
#include "proto/config.pb.h"

namespace mcil::model {

// everything that fixes tensor shapes, resolved from the config.
struct ModelDims {
  bool pixels = false;  // obs "pixels" (else "state")
  int image_size = 64;  // S x S RGB frames when pixels
  int Hm = 256, Hr = 256, Hq = 0, P = 32, G = 32, E = 8, Dpre = 512, M = 10, NB = 256;
  float beta = 0.01f;
  double ls_min = -7.0;  // model.log_scale_min: the mixture components' log-scale floor
  int post_layers = 1, prior_layers = 2, policy_layers = 1, goal_layers = 2;
  double prior_plan_share = 0;  // model.prior_plan_share: rows prior_plan_rows(B) act on the prior's plan
  // the batch rows B - k .. B - 1 whose policy NLL takes the plan from the prior (k of B).
  int prior_plan_rows(int B) const { return static_cast<int>(std::lround(prior_plan_share * B)); }
  int num_tasks = 18, vocab = 512;
  bool has_goal[kNumGoalKinds] = {true, false, false, false};  // encoders present (GoalKind)
  int max_B = 64, max_T = 32, max_L = 32;                      // initial workspace capacity
  // model.action_residual: mixture means += the pose in [-1,1] action units, a*pose + b per
  // dimension over the sim's action range (sim/action_space.h); off: the paper's head.
  bool residual = false;
  float res_a[kActionDim] = {}, res_b[kActionDim] = {};
  bool policy_mlp = false;  // model.policy "mlp": a memoryless MLP policy (else the LSTM)
  bool velocity = false;    // model.velocity_input: 8 pose-velocity floats after the perception
  int S_base() const { return pixels ? 64 + kProprioDim : kStateDim; }
  int post_H() const { return Hq > 0 ? Hq : Hr; }                    // posterior LSTM width per direction (Hq; 0: Hr)
  int S() const { return S_base() + (velocity ? kProprioDim : 0); }  // perception width
  int norm_dim() const { return pixels ? kProprioDim : kStateDim; }
};

// dims from the whole config: model sizes from cfg.model, image size from cfg.sim, the scratch
// vocabulary from cfg.model.vocab_size (or cfg.lang.vocab_size), encoders from the goal kinds of
// cfg.train.datasets (the obs goal encoder is always present: a play dataset is the
// point of MCIL), capacities from cfg.train. throws std::invalid_argument on a goal kind that
// does not match cfg.model.obs ("image" with state obs, "state" with pixels).
ModelDims dims_from_config(const proto::Config& cfg);

// the action coding of cfg.model (action_coding, relative_range, action_bins) over the sim's
// action range [sim_lo8, sim_hi8]: what the batch producers quantize with and the Policy
// decodes with. throws std::invalid_argument on an unknown coding or a range of the wrong size.
ActionQuantizer action_quantizer(const proto::ModelConfig& m, const float* sim_lo8, const float* sim_hi8);

// loss terms of one context dataset.
struct LossTerms {
  double nll = 0;   // action negative log-likelihood per valid frame (nats, summed over 8 dims)
  double kl = 0;    // KL(posterior || prior) per sequence (nats)
  double loss = 0;  // nll + beta * kl
  int frames = 0;   // valid frames
};

template <class F>
struct Workspace;  // model/workspace.h

template <class F>
class ModelT {
 public:
  // registers and allocates every parameter, initialises them from `seed` (PyTorch-default
  // uniform fan-in init), and sets the normalization to identity.
  ModelT(const ModelDims& d, uint64_t seed);
  ~ModelT();
  ModelT(const ModelT&) = delete;
  ModelT& operator=(const ModelT&) = delete;

  const ModelDims& dims() const { return d_; }
  nn::ParamsT<F>& params() { return p_; }
  const nn::ParamsT<F>& params() const { return p_; }
  BatchShape batch_shape() const;

  // observation normalization (x - mean) / std over norm_dim() floats (19 state, or the 8
  // proprio floats for pixels). stored in the parameter buffer (tensors "norm.mean" and
  // "norm.std", never given a gradient) so that checkpoints and published parameters carry it.
  // throws std::invalid_argument on a non-positive or non-finite std.
  void set_normalization(const float* mean, const float* std);
  // true for tensors that are not trained (norm.*): gradient checks skip them.
  bool is_frozen(int tensor_id) const;

  // the MCIL loss over K context-dataset batches (one per dataset): for each dataset its LMP
  // loss nll + beta * kl; total = sum / K. zeroes the gradient buffer, then accumulates the
  // gradient of `total` into params().grad(). plan noise eps ~ N(0,1) comes from `rng`.
  // terms (nullable) gets K entries. throws BatchError on an inconsistent batch.
  double loss_and_grad(const Batch* const* batches, int K, nn::Rng& rng, LossTerms* terms);
  // the same with the plan noise given: eps[k] is [B_k, P] (tests and reference comparison).
  // grad = false computes the loss only (and leaves the gradient buffer untouched).
  double loss_and_grad_eps(const Batch* const* batches, int K, const F* const* eps, LossTerms* terms, bool grad = true);

  // the loss of one batch (no gradient) with the plan set to the posterior's mean (the training
  // path with eps = 0) or, from_prior, to the prior's mean (what acting does): how much worse the
  // prior's plans are than the posterior's (`mcil fit-check`).
  double plan_loss(const Batch& b, bool from_prior, LossTerms* terms);

  // ---- pieces shared with the acting Policy (model/policy.h); all read-only on the model.
  // perception of n raw frames into out [n, S]. state: states [n,19]; pixels: pixels
  // [n,S,S,3] + proprio [n,8].
  void perceive(Workspace<F>& w, int n, const float* states, const uint8_t* pixels, const float* proprio, F* out) const;
  // latent goal z [B,G] from the goal fields of `b` (rows 0..B-1); perceived goal frames (kObs)
  // are read from `sg` [B,S].
  void encode_goal(Workspace<F>& w, const Batch& b, const F* sg, F* z) const;
  // prior p(z_p | s0, z): mu, sigma [B,P].
  void prior(Workspace<F>& w, int B, const F* s0, const F* z, F* mu, F* sigma) const;
  // posterior q(z_p | s, a) of B windows of T steps, row b valid for lens[b] steps: perceived
  // frames s [B*T,S] and actions in [-1,1] acont [B*T,8] (bin centres) → w.muq, w.sdq [B,P].
  // w must hold B x T (Workspace::reserve); its LSTM activations stay in w for the backward.
  void posterior(Workspace<F>& w, int B, int T, const int32_t* lens, const F* s, const F* acont) const;
  // one policy step for B rows: x [B, S+G+P] → mixture params [B, A*3M]; h, c [policy_layers,
  // B, Hr] carried in place (untouched by an MLP policy).
  void policy_step(Workspace<F>& w, int B, const F* x, F* h, F* c, F* mix) const;
  // model.action_residual (dims().residual): adds row i's pose (pose + i * pose_stride, 8
  // floats: gripper position, euler, fingers) in [-1,1] action units to every component mean
  // of mix row i ([N, 8, 3M]); a no-op when off. The loss and the acting policy both call it.
  void add_residual(F* mix, const float* pose, size_t pose_stride, int N) const;
  // model.velocity_input (dims().velocity): writes the 8 velocity floats of one perceived row
  // (s_row + S_base()) from the pose now and the previous step's pose (null: zeros); a no-op
  // when off.
  void set_velocity(F* s_row, const float* pose, const float* prev_pose) const;

 private:
  struct Linear {
    int w = -1, b = -1, in = 0, out = 0;
  };
  struct Mlp {
    std::vector<Linear> layers;  // ReLU between layers, none after the last
  };
  struct Lstm {
    int w_ih = -1, w_hh = -1, b = -1, C = 0, H = 0;
  };
  struct MlpWork;
  friend struct Workspace<F>;

  Linear add_linear(const std::string& name, int in, int out);
  Mlp add_mlp(const std::string& name, int in, int hidden, int layers, int out);
  Lstm add_lstm(const std::string& name, int C, int H);

  // forward of an MLP over B rows; activations kept in `acts` (one [B, width] per layer).
  const F* mlp_forward(const Mlp& m, std::vector<std::vector<F>>& acts, const F* x, int B) const;
  // backward; dacts is scratch of the same shape; dx (nullable) accumulates.
  void mlp_backward(const Mlp& m, std::vector<std::vector<F>>& acts, std::vector<std::vector<F>>& dacts, const F* x,
                    const F* dout, F* dx, int B);

  void vision_forward(Workspace<F>& w, int n, const uint8_t* pixels, const uint8_t* goal_pixels, int n_goal) const;
  void vision_backward(Workspace<F>& w, const uint8_t* pixels, const uint8_t* goal_pixels, int n, int n_goal);
  double dataset_forward_backward(Workspace<F>& w, const Batch& b, const F* eps, double scale, bool grad, LossTerms* t);

  ModelDims d_;
  bool plan_from_prior_ = false;  // plan_loss(from_prior): z_p = prior mean in the loss-only path
  nn::ParamsT<F> p_;
  int norm_mean_ = -1, norm_std_ = -1;
  Linear conv_[3];  // vision convs: w [OC,KH,KW,C]
  Linear vfc1_, vfc2_;
  Mlp goal_obs_, goal_lang_, goal_pre_;
  int tok_embed_ = -1, task_embed_ = -1;
  std::vector<Lstm> post_f_, post_b_, policy_;
  Linear post_out_, policy_out_;  // policy_out_: the LSTM policy's head
  Mlp prior_, policy_mlp_;        // policy_mlp_: the whole policy when dims().policy_mlp
  std::unique_ptr<Workspace<F>> train_ws_;
};

using Model = ModelT<float>;

}  // namespace mcil::model
