// the trainer fits a small synthetic dataset; the acting policy behaves (goals, replanning,
// swapping instructions, determinism); batches and configs with errors are refused clearly.
#include "model/trainer.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <vector>

#include "model/model.h"
#include "model/policy.h"
#include "model/synthetic.h"
#include "nn/layers.h"
#include "proto/config.h"
#include "tests/model/test_util.h"

namespace mcil::model {
namespace {

class ModelTrain : public ::testing::Test {
 protected:
  void SetUp() override { omp_set_num_threads(1); }
};

ModelDims small_dims(int vocab) {
  ModelDims d;
  d.Hm = 64, d.Hr = 64, d.P = 8, d.G = 16, d.M = 4;
  d.has_goal[int(GoalKind::kLangScratch)] = true;
  d.vocab = vocab;
  return d;
}

// mean |bin error| over the valid frames of the windows `l` of the bins that predict(i, t, bins8)
// gives for row i at step t (called in order, t = 0 first in each row).
template <class Predict>
double mean_bin_error(const Batch& l, Predict predict) {
  double err = 0;
  int64_t count = 0;
  for (int i = 0; i < l.B; ++i)
    for (int t = 0; t < l.lengths[i]; ++t) {
      int32_t bins[kActionDim];
      predict(i, t, bins);
      const int32_t* a = &l.actions[(size_t(i) * l.T + t) * kActionDim];
      for (int k = 0; k < kActionDim; ++k) err += std::abs(bins[k] - a[k]);
      count += kActionDim;
    }
  return err / double(count);
}

// the acting policy's mode actions (mean plans) on the language windows `l`, row i instructed
// with row goal_row[i]'s tokens.
double policy_bin_error(const Model& m, const Batch& l, const std::vector<int>& goal_row) {
  PolicyOptions po;
  po.sample_action = false, po.sample_plan = false;
  Policy pol(m, SyntheticPlay::quantizer(m.dims().NB), po);
  return mean_bin_error(l, [&](int i, int t, int32_t* bins) {
    if (t == 0) {
      const int g = goal_row[size_t(i)];
      pol.reset();
      pol.set_goal_tokens(&l.tokens[size_t(g) * l.L], l.token_lengths[size_t(g)]);
    }
    float a[kActionDim];
    pol.act(&l.states[(size_t(i) * l.T + t) * kStateDim], nullptr, nullptr, a);
    std::copy_n(pol.last_bins(), kActionDim, bins);
  });
}

// 600 steps on a fixed dataset of 16 episodes (6 tasks): the loss (near 8 ln 256 = 44 nats per
// frame at the start) must fall at least 1.4x, and the acting policy's mode actions, on 32
// language windows, must be at least 2x closer to the data than before training and closer than
// the best copy and constant predictors (measured 2026-12-25: loss 46 -> 24, policy 44 -> 3.4
// bins, copy 5.5, constant 42; MLP policy 46 -> 22, 44 -> 2.2. At 300 steps the LSTM policy was
// at 6.05, short of the copy predictor).
// catches: a policy that holds (copies) the current pose, or one that learns only the average action.
void fits_small_synthetic_dataset(bool mlp_policy) {
  SyntheticOptions so;
  so.episodes = 16;
  so.window_min = 8, so.window_max = 16, so.episode_steps = 24;
  SyntheticPlay play(so);
  ModelDims d = small_dims(play.vocab());
  d.policy_mlp = mlp_policy;
  Model m(d, 1);
  proto::TrainConfig tc;
  tc.set_lr(1e-2f);
  Trainer tr(m, tc);
  nn::Rng rng(2);
  Batch g, l;
  play.sample_goal_batch(g, 128, rng);
  const Batch* all[1] = {&g};
  float mean[kStateDim], sd[kStateDim];
  normalization_from_batches(all, 1, false, mean, sd);
  m.set_normalization(mean, sd);

  Batch ev;  // the evaluation windows (from the episodes trained on, as the baselines see them)
  nn::Rng ev_rng(77);
  play.sample_lang_batch(ev, 32, ev_rng);
  std::vector<int> matched(ev.B), shuffled(ev.B);
  for (int i = 0; i < ev.B; ++i) {
    matched[i] = i, shuffled[i] = -1;
    // the next window of another task (tokens[0] = 1 + task) lends its instruction
    for (int k = 1; k < ev.B && shuffled[i] < 0; ++k)
      if (ev.tokens[size_t((i + k) % ev.B) * ev.L] != ev.tokens[size_t(i) * ev.L]) shuffled[i] = (i + k) % ev.B;
    ASSERT_GE(shuffled[i], 0) << "the evaluation windows must span two tasks";
  }
  const double err0 = policy_bin_error(m, ev, matched);

  const int steps = 600;
  double first = 0, last = 0;
  for (int s = 0; s < steps; ++s) {
    play.sample_goal_batch(g, 16, rng);
    play.sample_lang_batch(l, 16, rng);
    const Batch* bs[2] = {&g, &l};
    const StepResult& r = tr.step(bs, 2);
    ASSERT_TRUE(std::isfinite(r.loss)) << "step " << s;
    if (s < 10) first += r.loss / 10;
    if (s >= steps - 10) last += r.loss / 10;
  }
  const double err1 = policy_bin_error(m, ev, matched);
  const double err_wrong_goal = policy_bin_error(m, ev, shuffled);

  // copy: the action is the current pose (state[0,8), on the action grid), quantized as the data.
  // its error is the distance moved per step (~8 bins for x/y/z, ~25 for the fingers) until the
  // pose reaches its target.
  const ActionQuantizer q = SyntheticPlay::quantizer(d.NB);
  const double err_copy = mean_bin_error(
      ev, [&](int i, int t, int32_t* bins) { q.quantize(&ev.states[(size_t(i) * ev.T + t) * kStateDim], bins); });
  // constant: the per-dimension median bin of the evaluated actions (the best constant for |error|)
  int32_t median[kActionDim];
  for (int k = 0; k < kActionDim; ++k) {
    std::vector<int32_t> v;
    for (int i = 0; i < ev.B; ++i)
      for (int t = 0; t < ev.lengths[i]; ++t) v.push_back(ev.actions[(size_t(i) * ev.T + t) * kActionDim + k]);
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    median[k] = v[v.size() / 2];
  }
  const double err_const = mean_bin_error(ev, [&](int, int, int32_t* bins) { std::copy_n(median, kActionDim, bins); });

  std::printf(
      "loss %.3f -> %.3f; policy mean |bin error| %.2f -> %.2f (another task's instruction %.2f); "
      "copy %.2f, constant %.2f\n",
      first, last, err0, err1, err_wrong_goal, err_copy, err_const);
  EXPECT_GT(first, 30.0);
  EXPECT_LT(last, first / 1.4);
  EXPECT_LT(err1, err0 / 2);
  EXPECT_LT(err1, err_copy) << "no better than holding the current pose";
  EXPECT_LT(err1, err_const) << "no better than a constant action";
  // another task's instruction is printed, not asserted: on these 16 episodes the state names
  // the task (the block-field noise tells the episodes apart), so a goal-blind policy can fit
  // them, and this one nearly is one (measured 2026-12-25: 3.42 -> 3.72 bins with another task's
  // instruction, 5.59 -> 6.00 on the first step of each window alone; MLP policy 2.20 -> 2.23).
  // That the policy reads its instruction is shown on real play by `mcil fit-check
  // --instructions` (docs/learning.md finding 33).
  EXPECT_EQ(tr.steps(), steps);
  // the normalization is carried in the parameters and not trained
  const auto& p = m.params();
  EXPECT_FLOAT_EQ(p.value(p.id("norm.std"))[3], sd[3]);
  EXPECT_FLOAT_EQ(p.value(p.id("norm.mean"))[5], mean[5]);
}

TEST_F(ModelTrain, FitsSmallSyntheticDataset) { fits_small_synthetic_dataset(false); }

// model.policy "mlp".
TEST_F(ModelTrain, MlpPolicyFitsSmallSyntheticDataset) { fits_small_synthetic_dataset(true); }

// an MLP policy has no memory: with a plan from the current observation at every step (replan
// every step, mean plans, mode actions), each step's mixture is what a fresh policy gives on that
// observation alone. Its tensors replace the LSTM's.
TEST_F(ModelTrain, MlpPolicyActsFromTheCurrentObservationOnly) {
  ModelDims d = small_dims(20);
  d.policy_mlp = true;
  d.policy_layers = 2;
  Model m(d, 4);
  const auto& p = m.params();
  EXPECT_GE(p.id("policy.fc3.w"), 0);
  EXPECT_THROW(p.id("policy.l0.w_ih"), std::exception);
  EXPECT_THROW(p.id("policy.out.w"), std::exception);
  PolicyOptions po;
  po.replan_every = 1;
  po.sample_plan = false;
  po.sample_action = false;
  const ActionQuantizer q = SyntheticPlay::quantizer(d.NB);
  const int32_t ids[2] = {1, 2};
  auto obs = [](int t, float* s) {
    for (int i = 0; i < kStateDim; ++i) s[i] = 0.2f * std::sin(0.7f * float(t) + 0.3f * float(i));
  };
  const size_t row = size_t(kActionDim) * 3 * d.M;
  Policy run(m, q, po);
  run.set_goal_tokens(ids, 2);
  float s[kStateDim], a[kActionDim];
  std::vector<float> first;
  for (int t = 0; t < 5; ++t) {
    obs(t, s);
    run.act(s, nullptr, nullptr, a);
    const std::vector<float> got(run.last_mixture(), run.last_mixture() + row);
    Policy fresh(m, q, po);
    fresh.set_goal_tokens(ids, 2);
    fresh.act(s, nullptr, nullptr, a);
    for (size_t k = 0; k < row; ++k) ASSERT_EQ(got[k], fresh.last_mixture()[k]) << "step " << t;
    if (t == 0) first = got;
    if (t == 4) {
      EXPECT_NE(got, first) << "a different observation must give a different mixture";
    }
  }
}

TEST_F(ModelTrain, PolicyGoalsReplanAndSwap) {
  ModelDims d = small_dims(20);
  for (bool& h : d.has_goal) h = true;
  Model m(d, 4);
  PolicyOptions po;
  po.replan_every = 3;
  po.seed = 9;
  const ActionQuantizer q = SyntheticPlay::quantizer(d.NB);
  Policy a(m, q, po), b(m, q, po);
  float s[kStateDim] = {};
  float act[kActionDim];
  EXPECT_THROW(a.act(s, nullptr, nullptr, act), std::logic_error);
  const int32_t ids1[3] = {1, 2, 3}, ids2[2] = {7, 8};
  a.set_goal_tokens(ids1, 3);
  b.set_goal_tokens(ids1, 3);
  std::vector<float> z1(a.latent_goal(), a.latent_goal() + d.G);
  for (int t = 0; t < 7; ++t) {
    float x[kActionDim], y[kActionDim];
    a.act(s, nullptr, nullptr, x);
    b.act(s, nullptr, nullptr, y);
    for (int k = 0; k < kActionDim; ++k) {
      EXPECT_EQ(x[k], y[k]) << "same seed, same inputs: same actions";
      EXPECT_GE(x[k], -1.f);
      EXPECT_LE(x[k], 1.f);
    }
  }
  EXPECT_EQ(a.plans(), 3);     // steps 0, 3, 6
  a.set_goal_tokens(ids2, 2);  // a new instruction mid-episode: new latent goal, immediate replan
  EXPECT_NE(std::vector<float>(a.latent_goal(), a.latent_goal() + d.G), z1);
  a.act(s, nullptr, nullptr, act);
  EXPECT_EQ(a.plans(), 4);
  EXPECT_EQ(a.steps(), 8);
  // every goal kind
  std::vector<float> emb(d.Dpre, 0.5f);
  a.set_goal_embedding(emb.data());
  a.act(s, nullptr, nullptr, act);
  a.set_goal_state(s);
  a.act(s, nullptr, nullptr, act);
  a.set_goal_task(3);
  a.act(s, nullptr, nullptr, act);
  EXPECT_THROW(a.set_goal_task(d.num_tasks), std::invalid_argument);
  const int32_t bad[1] = {d.vocab};
  EXPECT_THROW(a.set_goal_tokens(bad, 1), std::invalid_argument);
  EXPECT_THROW(a.set_goal_image(nullptr, nullptr), std::invalid_argument);
}

// set_goal_demo (`mcil eval --method posterior`): acting teacher-forced on the demonstration's own
// states with its goal gives, step by step, the mixtures of the loss with the posterior's mean
// plan (Model::plan_loss), one plan for the whole window however often the options replan; the
// prior's mean plan gives another NLL (so the check can tell them apart). A later goal of another
// kind replans as usual again.
// catches: a plan from the prior, a replan or LSTM reset inside the demonstration, a posterior
// that reads other frames than the loss's.
TEST_F(ModelTrain, PolicyDemoGoalActsWithThePosteriorsPlanAsTheLossDoes) {
  SyntheticOptions so;
  so.episodes = 4;
  so.window_min = 8, so.window_max = 12, so.episode_steps = 16;
  SyntheticPlay play(so);
  ModelDims d = small_dims(play.vocab());
  d.has_goal[int(GoalKind::kObs)] = true;
  Model m(d, 5);
  Batch g;
  nn::Rng rng(3);
  play.sample_goal_batch(g, 1, rng);
  const int L = g.lengths[0];
  ASSERT_GE(L, 8);
  LossTerms post, prior;
  m.plan_loss(g, false, &post);
  m.plan_loss(g, true, &prior);
  const double tol = 1e-6 * std::fabs(post.nll);
  ASSERT_GT(std::fabs(post.nll - prior.nll), 10 * tol) << "the posterior's and the prior's plans must differ";

  PolicyOptions po;
  po.replan_every = 2;
  po.sample_plan = false, po.sample_action = false;
  Policy pol(m, SyntheticPlay::quantizer(d.NB), po);
  {  // another goal first: the LSTM state it leaves must not reach the demonstration's window
    pol.set_goal_state(&g.states[size_t(L - 1) * kStateDim]);
    float a[kActionDim];
    for (int t = 0; t < 3; ++t) pol.act(&g.states[size_t(t) * kStateDim], nullptr, nullptr, a);
  }
  const int64_t plans_before = pol.plans();
  pol.set_goal_demo(g.goal_states.data(), g.states.data(), g.actions.data(), L);
  double nll = 0;
  for (int t = 0; t < L; ++t) {
    float a[kActionDim], lp[kActionDim];
    pol.act(&g.states[size_t(t) * kStateDim], nullptr, nullptr, a);
    nn::logistic_mixture_forward<float>(lp, pol.last_mixture(), &g.actions[size_t(t) * kActionDim], 1, kActionDim, d.M,
                                        d.NB, d.ls_min);
    for (float v : lp) nll -= v;
  }
  nll /= L;
  EXPECT_NEAR(nll, post.nll, tol);
  EXPECT_EQ(pol.plans(), plans_before + 1);

  pol.set_goal_state(g.goal_states.data());
  float a[kActionDim];
  for (int t = 0; t < 3; ++t) pol.act(&g.states[0], nullptr, nullptr, a);
  EXPECT_EQ(pol.plans(), plans_before + 3) << "a goal state replans every 2 steps again";

  int32_t bad[kActionDim] = {};
  bad[3] = d.NB;
  EXPECT_THROW(pol.set_goal_demo(g.goal_states.data(), g.states.data(), bad, 1), std::invalid_argument);
  EXPECT_THROW(pol.set_goal_demo(g.goal_states.data(), g.states.data(), g.actions.data(), 0), std::invalid_argument);
}

// control_stride 3: the model runs on calls 0, 3, 6, ... and the calls between repeat its action
// (a state that changes every call shows that they do not look at it); a new goal acts at once.
TEST_F(ModelTrain, PolicyResetOnReplanActsAsAFreshPolicyFromEachReplan) {
  // eval.reset_on_replan: at every replan the LSTM state is zeroed, so from a replan on the policy
  // gives what a fresh policy gives on the same observations; with the state carried it does not.
  ModelDims d = small_dims(20);
  Model m(d, 4);
  PolicyOptions po;
  po.replan_every = 2;
  po.sample_plan = false;  // mean plans and mode actions: deterministic
  po.sample_action = false;
  const ActionQuantizer q = SyntheticPlay::quantizer(d.NB);
  const int32_t ids[2] = {1, 2};
  auto obs = [](int t, float* s) {
    for (int i = 0; i < kStateDim; ++i) s[i] = 0.2f * std::sin(0.7f * float(t) + 0.3f * float(i));
  };
  auto mixtures = [&](bool reset, int from, int n) {
    PolicyOptions o = po;
    o.reset_on_replan = reset;
    Policy p(m, q, o);
    p.set_goal_tokens(ids, 2);
    std::vector<float> out;
    float s[kStateDim], a[kActionDim];
    for (int t = from; t < from + n; ++t) {
      obs(t, s);
      p.act(s, nullptr, nullptr, a);
      const float* mx = p.last_mixture();
      out.insert(out.end(), mx, mx + kActionDim * 3 * d.M);
    }
    return out;
  };
  const size_t row = size_t(kActionDim) * 3 * d.M;
  const std::vector<float> reset = mixtures(true, 0, 6), carried = mixtures(false, 0, 6);
  for (int from : {2, 4}) {
    const std::vector<float> fresh = mixtures(true, from, 2);
    for (size_t k = 0; k < 2 * row; ++k) ASSERT_EQ(reset[from * row + k], fresh[k]) << "from step " << from;
    double diff = 0;
    for (size_t k = 0; k < 2 * row; ++k) diff = std::max(diff, double(std::fabs(carried[from * row + k] - fresh[k])));
    EXPECT_GT(diff, 1e-4) << "with the state carried, step " << from << " should differ from a fresh start";
  }
}

// eval.plan_temperature: plans are mean + t * std * noise. t = 0 acts exactly as mean plans; the
// same noise at t = 1 and t = 2 moves the mixtures, t = 2 further from the mean plan's.
TEST_F(ModelTrain, PolicyPlanTemperatureScalesThePlanNoise) {
  ModelDims d = small_dims(20);
  Model m(d, 4);
  const ActionQuantizer q = SyntheticPlay::quantizer(d.NB);
  const int32_t ids[2] = {1, 2};
  auto mixtures = [&](bool sample, float temp) {
    PolicyOptions o;
    o.replan_every = 2;
    o.sample_plan = sample;
    o.plan_temperature = temp;
    o.sample_action = false;
    o.reset_on_replan = true;
    o.seed = 9;
    Policy p(m, q, o);
    p.set_goal_tokens(ids, 2);
    std::vector<float> out;
    float s[kStateDim], a[kActionDim];
    for (int t = 0; t < 6; ++t) {
      for (int i = 0; i < kStateDim; ++i) s[i] = 0.2f * std::sin(0.7f * float(t) + 0.3f * float(i));
      p.act(s, nullptr, nullptr, a);
      out.insert(out.end(), p.last_mixture(), p.last_mixture() + kActionDim * 3 * d.M);
    }
    return out;
  };
  const std::vector<float> mean = mixtures(false, 1), t0 = mixtures(true, 0), t1 = mixtures(true, 1),
                           t2 = mixtures(true, 2);
  EXPECT_EQ(t0, mean);
  auto dist = [&](const std::vector<float>& x) {
    double s = 0;
    for (size_t k = 0; k < x.size(); ++k) s += (x[k] - mean[k]) * double(x[k] - mean[k]);
    return std::sqrt(s);
  };
  EXPECT_GT(dist(t1), 1e-4);
  EXPECT_GT(dist(t2), 1.2 * dist(t1));
  PolicyOptions bad;
  bad.plan_temperature = -1;
  EXPECT_THROW(Policy(m, q, bad), std::invalid_argument);
}

TEST_F(ModelTrain, PolicyControlStrideHoldsEachActionAndActsAtOnceOnANewGoal) {
  ModelDims d = small_dims(20);
  Model m(d, 4);
  PolicyOptions po;
  po.replan_every = 2;
  po.control_stride = 3;
  po.seed = 5;
  const ActionQuantizer q = SyntheticPlay::quantizer(d.NB);
  Policy a(m, q, po);
  PolicyOptions po1 = po;
  po1.control_stride = 1;
  Policy ref(m, q, po1);  // the same model stepped once per decision
  const int32_t ids[2] = {1, 2}, ids2[2] = {5, 6};
  a.set_goal_tokens(ids, 2);
  ref.set_goal_tokens(ids, 2);
  float s[kStateDim] = {}, x[kActionDim], held[kActionDim], y[kActionDim];
  for (int t = 0; t < 9; ++t) {
    for (int i = 0; i < kStateDim; ++i) s[i] = 0.1f * float(t) - 0.03f * float(i);
    ASSERT_EQ(a.holding(), t % 3 != 0) << "call " << t;
    if (t % 3 == 0)
      a.act(s, nullptr, nullptr, x);
    else
      a.act(nullptr, nullptr, nullptr, x);  // a held step does not look at its observation
    if (t % 3 == 0) {
      ref.act(s, nullptr, nullptr, y);
      for (int k = 0; k < kActionDim; ++k) ASSERT_EQ(x[k], y[k]) << "decision at call " << t;
      std::copy_n(x, kActionDim, held);
    } else {
      for (int k = 0; k < kActionDim; ++k) ASSERT_EQ(x[k], held[k]) << "held at call " << t;
    }
  }
  EXPECT_EQ(a.steps(), 3);
  EXPECT_EQ(a.plans(), 2);        // decisions 0 and 2 (replan_every counts decisions)
  a.act(s, nullptr, nullptr, x);  // call 9: a decision
  EXPECT_EQ(a.steps(), 4);
  a.set_goal_tokens(ids2, 2);  // mid-hold: the next call decides with the new goal
  a.act(s, nullptr, nullptr, x);
  EXPECT_EQ(a.steps(), 5);
  EXPECT_EQ(a.plans(), 3);
  a.reset();
  a.act(s, nullptr, nullptr, x);
  EXPECT_EQ(a.steps(), 1);
  po.control_stride = 0;
  EXPECT_THROW(Policy(m, q, po), std::invalid_argument);
}

// model.action_residual: with every weight zero the network outputs zero, so each component's
// mean is the pose and the mode action holds the gripper where it is (to within a bin); the
// same model without the residual puts every dimension at the middle of its range instead.
TEST_F(ModelTrain, ResidualMeansHoldThePoseWhenTheNetworkOutputsZero) {
  proto::Config cfg = load_config("cpu");
  cfg.mutable_model()->set_mlp_hidden(16);
  cfg.mutable_model()->set_rnn_hidden(16);
  const float lo[kActionDim] = {-0.55f, -0.6f, -0.12f, -1.6f, -0.6f, -3.1416f, 0.0f, 0.0f},
              hi[kActionDim] = {0.6f, 0.42f, 0.4f, 1.6f, 0.6f, 3.1416f, 0.05f, 0.05f};  // sim/action_space.h
  const float pose[kStateDim] = {0.3f, -0.2f, 0.15f, 0.4f, -0.1f, 1.2f, 0.01f, 0.045f};
  for (bool residual : {true, false}) {
    cfg.mutable_model()->set_action_residual(residual);
    Model m(dims_from_config(cfg), 3);
    std::fill_n(m.params().value(), m.params().size(), 0.0f);
    std::vector<float> mean(kStateDim, 0.f), sd(kStateDim, 1.f);
    m.set_normalization(mean.data(), sd.data());
    PolicyOptions po;
    po.sample_action = false, po.sample_plan = false;
    Policy pol(m, action_quantizer(cfg.model(), lo, hi), po);
    pol.set_goal_state(pose);
    float a[kActionDim];
    pol.act(pose, nullptr, nullptr, a);
    for (int j = 0; j < kActionDim; ++j) {
      const float bin = (hi[j] - lo[j]) / 255.f;
      if (residual)
        EXPECT_NEAR(a[j], pose[j], 0.51f * bin) << "dim " << j;
      else
        EXPECT_NEAR(a[j], 0.5f * (lo[j] + hi[j]), 0.51f * bin) << "dim " << j;
    }
  }
  cfg.mutable_model()->set_action_residual(true);
  cfg.mutable_model()->set_action_coding("relative");
  EXPECT_THROW(dims_from_config(cfg), std::invalid_argument);
}

// model.velocity_input: the acting policy feeds the pose change since its previous decision, so
// two policies that see the same observation after different previous ones act differently,
// and after reset() (no previous pose) they act alike again. (The loss side is in
// ModelGradcheck.VelocityInputStateAndPixels.)
TEST_F(ModelTrain, VelocityInputUsesThePreviousDecisionsPose) {
  proto::Config cfg = load_config("cpu");
  cfg.mutable_model()->set_mlp_hidden(16);
  cfg.mutable_model()->set_rnn_hidden(16);
  cfg.mutable_model()->set_velocity_input(true);
  cfg.mutable_model()->set_control_stride(1);
  const ModelDims d = dims_from_config(cfg);
  EXPECT_EQ(d.S(), kStateDim + kProprioDim);
  Model m(d, 3);
  std::vector<float> mean(kStateDim, 0.f), sd(kStateDim, 0.1f);
  m.set_normalization(mean.data(), sd.data());
  const float lo[kActionDim] = {-1, -1, -1, -1, -1, -1, 0, 0}, hi[kActionDim] = {1, 1, 1, 1, 1, 1, 0.05f, 0.05f};
  PolicyOptions po;
  po.sample_action = false, po.sample_plan = false, po.replan_every = 100;
  Policy a(m, action_quantizer(cfg.model(), lo, hi), po), b(m, action_quantizer(cfg.model(), lo, hi), po);
  float s0[kStateDim] = {}, s1[kStateDim] = {}, s2[kStateDim] = {};
  for (int i = 0; i < kStateDim; ++i) s0[i] = 0.01f * i, s1[i] = s0[i], s2[i] = s0[i];
  s1[0] += 0.3f, s1[2] -= 0.2f;  // a different previous pose
  a.set_goal_state(s0);
  b.set_goal_state(s0);
  float x[kActionDim], y[kActionDim];
  a.act(s0, nullptr, nullptr, x);
  b.act(s1, nullptr, nullptr, y);
  a.act(s2, nullptr, nullptr, x);
  b.act(s2, nullptr, nullptr, y);
  const int32_t* pa = a.last_bins();
  std::vector<int32_t> bins_a(pa, pa + kActionDim), bins_b(b.last_bins(), b.last_bins() + kActionDim);
  // the LSTM state differs too (its first inputs differed); a fresh start isolates the velocity
  a.reset();
  b.reset();
  a.act(s2, nullptr, nullptr, x);
  b.act(s2, nullptr, nullptr, y);
  for (int k = 0; k < kActionDim; ++k) EXPECT_EQ(x[k], y[k]) << "after reset both see no velocity";
  EXPECT_NE(bins_a, bins_b) << "the same observation after different previous poses";
}

TEST(ModelBatch, BadBatchesAreRefusedByName) {
  ModelDims d = testing::tiny_dims(false);
  ModelT<double> m(d, 1);
  nn::Rng rng(1);
  Batch b = testing::random_batch(d, GoalKind::kLangScratch, 2, 4, 3, rng);
  std::vector<double> eps(size_t(2) * d.P, 0.0);
  const double* ep[1] = {eps.data()};
  auto expect_error = [&](Batch x, const std::string& what) {
    const Batch* bp[1] = {&x};
    try {
      m.loss_and_grad_eps(bp, 1, ep, nullptr, false);
      ADD_FAILURE() << "accepted a batch with a bad " << what;
    } catch (const BatchError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  Batch x = b;
  x.actions[3] = 256;
  expect_error(x, "actions[0,0,3]");
  x = b;
  x.lengths[1] = 1;
  expect_error(x, "lengths[1]");
  x = b;
  x.tokens[0] = d.vocab;
  x.token_lengths[0] = 3;
  expect_error(x, "tokens[0,0]");
  x = b;
  x.states.pop_back();
  expect_error(x, "states");
  x = b;
  x.states[5] = NAN;
  expect_error(x, "non-finite");
  x = b;
  x.goal = GoalKind::kTaskId;
  expect_error(x, "task_ids");
}

TEST(ModelConfig, DimsFromConfigs) {
  const proto::Config cpu = load_config("cpu");
  const ModelDims c = dims_from_config(cpu);
  EXPECT_FALSE(c.pixels);
  EXPECT_TRUE(c.has_goal[int(GoalKind::kObs)]);
  EXPECT_TRUE(c.has_goal[int(GoalKind::kLangScratch)]);
  EXPECT_FALSE(c.has_goal[int(GoalKind::kTaskId)]);
  // the posterior's width follows model.posterior_hidden, 0 meaning rnn_hidden, and shapes its weights
  EXPECT_EQ(dims_from_config(load_config("cpu", {"model.posterior_hidden=0"})).post_H(), 256);
  const ModelDims narrow = dims_from_config(load_config("cpu", {"model.posterior_hidden=96"}));
  EXPECT_EQ(narrow.post_H(), 96);
  EXPECT_EQ(narrow.Hr, 256);
  Model narrow_model(narrow, 0);
  const auto& p_hh = narrow_model.params();
  EXPECT_EQ(p_hh.info(p_hh.id("posterior.l0.fwd.w_hh")).shape, (std::vector<int64_t>{4 * 96, 96}));
  EXPECT_THROW(load_config("cpu", {"model.posterior_hidden=-1"}), std::exception);
  const proto::Config paper = load_config("paper");
  const ModelDims p = dims_from_config(paper);
  EXPECT_TRUE(p.pixels);
  EXPECT_EQ(p.Hr, 2048);
  EXPECT_EQ(p.P, 256);
  EXPECT_EQ(p.post_layers, 2);
  EXPECT_EQ(p.prior_layers, 4);
  EXPECT_EQ(p.policy_layers, 2);
  EXPECT_EQ(p.max_B, 64);
  // a state goal with pixel observations is refused by name
  proto::Config bad = paper;
  bad.mutable_train()->mutable_datasets(0)->set_goal("state");
  EXPECT_THROW(dims_from_config(bad), std::invalid_argument);
  EXPECT_THROW(load_config("cpu", {"model.policy_layers=0"}), ConfigError);
  EXPECT_THROW(load_config("cpu", {"model.policy=gru"}), ConfigError);
  EXPECT_TRUE(dims_from_config(load_config("cpu", {"model.policy=mlp"})).policy_mlp);
  EXPECT_FALSE(dims_from_config(load_config("cpu")).policy_mlp);
}

}  // namespace
}  // namespace mcil::model
