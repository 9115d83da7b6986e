#include "model/policy.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "model/workspace.h"
#include "nn/layers.h"

namespace mcil::model {

Policy::Policy(const Model& model, const ActionQuantizer& quantizer, PolicyOptions opt)
    : m_(model), q_(quantizer), opt_(opt), w_(std::make_unique<Workspace<float>>(model.dims())), rng_(opt.seed) {
  const ModelDims& d = m_.dims();
  if (opt_.replan_every < 1) throw std::invalid_argument("PolicyOptions.replan_every must be >= 1");
  if (!(opt_.plan_temperature >= 0)) throw std::invalid_argument("PolicyOptions.plan_temperature must be >= 0");
  if (opt_.control_stride < 1) throw std::invalid_argument("PolicyOptions.control_stride must be >= 1");
  if (q_.bins != d.NB)
    throw std::invalid_argument("ActionQuantizer has " + std::to_string(q_.bins) + " bins, the model " +
                                std::to_string(d.NB));
  w_->reserve(1, 1, 1);
  z_.assign(d.G, 0.f);
  s_.assign(d.S(), 0.f);
  mu_.assign(d.P, 0.f);
  sd_.assign(d.P, 0.f);
  zp_.assign(d.P, 0.f);
  x_.assign(d.S() + d.G + d.P, 0.f);
  h_.assign(size_t(d.policy_layers) * d.Hr, 0.f);
  c_.assign(size_t(d.policy_layers) * d.Hr, 0.f);
  mix_.assign(size_t(kActionDim) * 3 * d.M, 0.f);
  goal_.B = 1;
  goal_.T = 2;
}

Policy::~Policy() = default;

void Policy::reset() {
  std::fill(h_.begin(), h_.end(), 0.f);
  std::fill(c_.begin(), c_.end(), 0.f);
  steps_ = 0;
  since_plan_ = 0;
  hold_left_ = 0;
  have_prev_ = false;
  need_plan_ = true;
}

void Policy::reset(uint64_t noise_seed) {
  reset();
  rng_ = nn::Rng(noise_seed);
}

void Policy::set_goal_tokens(const int32_t* ids, int n) {
  const ModelDims& d = m_.dims();
  if (!d.has_goal[int(GoalKind::kLangScratch)]) throw std::invalid_argument("the model has no lang_scratch encoder");
  if (n < 1) throw std::invalid_argument("set_goal_tokens: an instruction needs at least one token");
  for (int i = 0; i < n; ++i)
    if (ids[i] < 0 || ids[i] >= d.vocab)
      throw std::invalid_argument("set_goal_tokens: token " + std::to_string(i) + " = " + std::to_string(ids[i]) +
                                  " is outside the vocabulary 0.." + std::to_string(d.vocab - 1));
  goal_.goal = GoalKind::kLangScratch;
  goal_.L = n;
  goal_.tokens.assign(ids, ids + n);
  goal_.token_lengths.assign(1, n);
  m_.encode_goal(*w_, goal_, nullptr, z_.data());
  has_goal_ = true;
  need_plan_ = true;
  demo_plan_ = false;
}

void Policy::set_goal_embedding(const float* v) {
  const ModelDims& d = m_.dims();
  if (!d.has_goal[int(GoalKind::kLangPretrained)])
    throw std::invalid_argument("the model has no lang_pretrained encoder");
  goal_.goal = GoalKind::kLangPretrained;
  goal_.lang_embed.assign(v, v + d.Dpre);
  m_.encode_goal(*w_, goal_, nullptr, z_.data());
  has_goal_ = true;
  need_plan_ = true;
  demo_plan_ = false;
}

void Policy::encode_obs_goal(const float* state19, const uint8_t* rgb, const float* proprio8) {
  std::vector<float>& sg = s_;  // scratch: act() perceives again before using s_
  m_.perceive(*w_, 1, state19, rgb, proprio8, sg.data());
  goal_.goal = GoalKind::kObs;
  m_.encode_goal(*w_, goal_, sg.data(), z_.data());
  has_goal_ = true;
  need_plan_ = true;
  demo_plan_ = false;
}

void Policy::set_goal_state(const float* state19) {
  if (m_.dims().pixels)
    throw std::invalid_argument("set_goal_state: the model takes pixel observations (set_goal_image)");
  encode_obs_goal(state19, nullptr, nullptr);
}

void Policy::set_goal_image(const uint8_t* rgb, const float* proprio8) {
  if (!m_.dims().pixels)
    throw std::invalid_argument("set_goal_image: the model takes state observations (set_goal_state)");
  encode_obs_goal(nullptr, rgb, proprio8);
}

void Policy::set_goal_task(int task_id) {
  const ModelDims& d = m_.dims();
  if (!d.has_goal[int(GoalKind::kTaskId)]) throw std::invalid_argument("the model has no task_id encoder");
  if (task_id < 0 || task_id >= d.num_tasks)
    throw std::invalid_argument("set_goal_task: task " + std::to_string(task_id) + " is not in 0.." +
                                std::to_string(d.num_tasks - 1));
  goal_.goal = GoalKind::kTaskId;
  goal_.task_ids.assign(1, task_id);
  m_.encode_goal(*w_, goal_, nullptr, z_.data());
  has_goal_ = true;
  need_plan_ = true;
  demo_plan_ = false;
}

void Policy::set_goal_demo(const float* goal_state19, const float* states, const int32_t* bins, int T) {
  const ModelDims& d = m_.dims();
  if (d.pixels) throw std::invalid_argument("set_goal_demo: the model takes pixel observations (state models only)");
  if (T < 1) throw std::invalid_argument("set_goal_demo: a demonstration needs at least one policy step");
  for (int i = 0; i < T * kActionDim; ++i)
    if (bins[i] < 0 || bins[i] >= d.NB)
      throw std::invalid_argument("set_goal_demo: action bin " + std::to_string(bins[i]) + " is outside 0.." +
                                  std::to_string(d.NB - 1));
  set_goal_state(goal_state19);
  const int S = d.S();
  w_->reserve(1, T, 1);
  std::vector<float> s(size_t(T) * S), acont(size_t(T) * kActionDim);
  m_.perceive(*w_, T, states, nullptr, nullptr, s.data());
  for (int t = 0; t < T; ++t)
    m_.set_velocity(s.data() + size_t(t) * S, states + size_t(t) * kStateDim,
                    t > 0 ? states + size_t(t - 1) * kStateDim : nullptr);
  for (int i = 0; i < T * kActionDim; ++i) acont[i] = float(nn::bin_center(bins[i], d.NB));
  const int32_t len = T;
  m_.posterior(*w_, 1, T, &len, s.data(), acont.data());
  demo_mu_.assign(w_->muq.begin(), w_->muq.begin() + d.P);
  demo_sd_.assign(w_->sdq.begin(), w_->sdq.begin() + d.P);
  demo_plan_ = true;
  have_prev_ = false;  // a window's first step has no velocity
}

void Policy::act(const float* state19, const uint8_t* rgb, const float* proprio8, float* action8) {
  if (!has_goal_) throw std::logic_error("Policy::act: no goal set (set_goal_* first)");
  if (holding()) {  // the observation is not looked at (callers may skip rendering it)
    --hold_left_;
    std::copy_n(held_, kActionDim, action8);
    return;
  }
  const ModelDims& d = m_.dims();
  if (d.pixels ? (!rgb || !proprio8) : !state19)
    throw std::invalid_argument(d.pixels ? "Policy::act: pixel model needs rgb and proprio"
                                         : "Policy::act: state model needs state19");
  m_.perceive(*w_, 1, state19, rgb, proprio8, s_.data());
  const float* pose = d.pixels ? proprio8 : state19;
  m_.set_velocity(s_.data(), pose, have_prev_ ? prev_pose_ : nullptr);
  std::copy_n(pose, kProprioDim, prev_pose_);
  have_prev_ = true;
  if (need_plan_ || (!demo_plan_ && since_plan_ >= opt_.replan_every)) {
    if (demo_plan_) {
      std::copy(demo_mu_.begin(), demo_mu_.end(), mu_.begin());
      std::copy(demo_sd_.begin(), demo_sd_.end(), sd_.begin());
    } else {
      m_.prior(*w_, 1, s_.data(), z_.data(), mu_.data(), sd_.data());
    }
    const float temp = opt_.plan_temperature;
    for (int i = 0; i < d.P; ++i) zp_[i] = opt_.sample_plan ? mu_[i] + temp * sd_[i] * float(rng_.normal()) : mu_[i];
    if (opt_.reset_on_replan || demo_plan_) {
      std::fill(h_.begin(), h_.end(), 0.f);
      std::fill(c_.begin(), c_.end(), 0.f);
    }
    since_plan_ = 0;
    need_plan_ = false;
    ++plans_;
  }
  nn::concat_forward<float>(x_.data(), {{s_.data(), d.S()}, {z_.data(), d.G}, {zp_.data(), d.P}}, 1);
  m_.policy_step(*w_, 1, x_.data(), h_.data(), c_.data(), mix_.data());
  m_.add_residual(mix_.data(), d.pixels ? proprio8 : state19, 0, 1);
  if (opt_.sample_action)
    nn::logistic_mixture_sample(bins_, mix_.data(), rng_, 1, kActionDim, d.M, d.NB, d.ls_min);
  else
    nn::logistic_mixture_mode(bins_, mix_.data(), 1, kActionDim, d.M, d.NB, d.ls_min);
  q_.dequantize(bins_, d.pixels ? proprio8 : state19, action8);
  std::copy_n(action8, kActionDim, held_);
  hold_left_ = opt_.control_stride - 1;
  ++steps_;
  ++since_plan_;
}

}  // namespace mcil::model
