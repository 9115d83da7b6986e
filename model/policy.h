// acting with a trained model (paper appendix "Test time details"): encode the instruction (or
// goal) once, sample a plan from the prior, replan every k steps, keep the policy LSTM state,
// and turn each observation into an 8-float action. A new goal can be set at any step: the
// next act() replans with it, keeping the LSTM state (model/README.md §Acting).
//
// A Policy reads the model's parameters and owns its own workspace and state, so several
// policies (one per environment or thread) can share one model that nobody writes to while
// they act.
#pragma once
#include <cstdint>
#include <memory>
#include <vector>

#include "model/batch.h"
#include "model/model.h"
#include "nn/params.h"

namespace mcil::model {

struct PolicyOptions {
  int replan_every = 8;          // steps between plans sampled from the prior (>= 1)
  bool sample_plan = true;       // sample z_p from the prior (false: its mean)
  float plan_temperature = 1;    // sampled z_p = mean + plan_temperature * std * fresh noise
  bool sample_action = true;     // sample the logistic mixture (false: its mode)
  bool reset_on_replan = false;  // zero the LSTM state at every replan (training windows start from zero)
  int control_stride = 1;        // model.control_stride: a new action every this many act() calls, held between
  uint64_t seed = 1;
};

template <class F>
struct Workspace;

class Policy {
 public:
  // `model` must outlive the policy; `quantizer` maps bins to the sim's action range.
  Policy(const Model& model, const ActionQuantizer& quantizer, PolicyOptions opt = {});
  ~Policy();

  // goals; each replaces the current one and forces a replan at the next act().
  void set_goal_tokens(const int32_t* ids, int n);                 // scratch subword ids (< vocab), n >= 1
  void set_goal_embedding(const float* v);                         // pretrained sentence embedding [Dpre]
  void set_goal_state(const float* state19);                       // goal state (state obs)
  void set_goal_image(const uint8_t* rgb, const float* proprio8);  // goal image (pixel obs)
  void set_goal_task(int task_id);
  // a diagnostic goal: the goal state, and the plan the posterior gives a demonstration of T policy
  // steps (states [T,19], action bins [T,8] as a training window holds them) instead of the prior's,
  // held for the whole goal as one training window (no replanning; the LSTM starts from zero and
  // the velocity input at 0 at the goal's first act()). It tells whether a failure is the prior's plan or the policy's
  // decoding
  // (`mcil eval --method posterior`). State models only; T >= 1.
  void set_goal_demo(const float* goal_state19, const float* states, const int32_t* bins, int T);
  bool has_goal() const { return has_goal_; }

  // zero the LSTM state and the step counter (new episode); the goal is kept.
  void reset();
  // reset(), and the plan and action noise restart from noise_seed: an episode's draws then
  // depend on its own seed only, not on the episodes this Policy ran before.
  void reset(uint64_t noise_seed);

  // one control step: observation (state19 for state obs; rgb [S,S,3] + proprio8 for pixels;
  // the other pointer may be null) → action8 in the quantizer's range. throws std::logic_error
  // if no goal was set. With control_stride N the model runs on every N-th call (and on the
  // first call after a new goal) and the calls between return the same action.
  void act(const float* state19, const uint8_t* rgb, const float* proprio8, float* action8);
  // true when the next act() repeats the held action without looking at its observation
  // (control_stride > 1, between decisions): a pixel caller need not render that frame.
  bool holding() const { return hold_left_ > 0 && !need_plan_; }
  // the bins chosen at the last act() (for tests and logging).
  const int32_t* last_bins() const { return bins_; }
  // the mixture parameters of the last decision ([8, 3M], nn/layers.h layout), for diagnostics.
  const float* last_mixture() const { return mix_.data(); }
  int64_t steps() const { return steps_; }                // policy steps (model evaluations), not act() calls
  int64_t plans() const { return plans_; }                // plans sampled so far
  const float* latent_goal() const { return z_.data(); }  // [G]

 private:
  void encode_obs_goal(const float* state19, const uint8_t* rgb, const float* proprio8);

  const Model& m_;
  ActionQuantizer q_;
  PolicyOptions opt_;
  std::unique_ptr<Workspace<float>> w_;
  nn::Rng rng_;
  Batch goal_;  // a one-row batch holding the goal fields
  std::vector<float> z_, s_, mu_, sd_, zp_, x_, h_, c_, mix_;
  int32_t bins_[kActionDim] = {};
  float held_[kActionDim] = {};
  float prev_pose_[kProprioDim] = {};  // model.velocity_input: the pose at the previous decision
  bool have_prev_ = false;
  int hold_left_ = 0;                     // act() calls left that return held_
  std::vector<float> demo_mu_, demo_sd_;  // set_goal_demo: the posterior's plan distribution
  bool demo_plan_ = false;                // the plan comes from demo_mu_/demo_sd_, once per goal
  bool has_goal_ = false, need_plan_ = true;
  int64_t steps_ = 0, plans_ = 0, since_plan_ = 0;
};

}  // namespace mcil::model
