// finite-difference check of the gradient of the WHOLE MCIL loss (every encoder, two layers in
// every stack, state and pixel perception), in double precision with fixed plan noise.
//
// tolerance, per tensor: each checked entry |fd - analytic| <= 1e-5 * max(|fd|, |analytic|) +
// 1e-4 * S + 1e-12, S the tensor's largest |fd| over its checked entries (no absolute floor: a
// tensor whose gradients are all tiny is held to its own scale), and max |analytic| > S / 2 > 0.
// central differences of step 1e-5 (1e-6 or 1e-7 for an entry whose 1e-5 step crosses a ReLU
// kink). sampled entries per tensor (all of a small tensor's).
// catches: one tensor's gradient zeroed or scaled, however small its true gradient.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "model/model.h"
#include "tests/model/test_util.h"

namespace mcil::model {
namespace {

using testing::random_batch;
using testing::tiny_dims;

struct Fixture {
  std::vector<Batch> batches;
  std::vector<std::vector<double>> eps;
  std::vector<const Batch*> bp;
  std::vector<const double*> ep;
};

Fixture make_fixture(const ModelDims& d, const std::vector<GoalKind>& kinds, uint64_t seed) {
  nn::Rng rng(seed);
  Fixture f;
  for (GoalKind k : kinds) f.batches.push_back(random_batch(d, k, 3, 5, 4, rng));
  for (auto& b : f.batches) {
    f.eps.emplace_back(size_t(b.B) * d.P);
    rng.fill_normal(f.eps.back().data(), f.eps.back().size());
  }
  for (auto& b : f.batches) f.bp.push_back(&b);
  for (auto& e : f.eps) f.ep.push_back(e.data());
  return f;
}

void check_gradients(const ModelDims& d, const std::vector<GoalKind>& kinds, int per_tensor) {
  ModelT<double> m(d, 3);
  // non-trivial normalization so that it is part of what is checked
  std::vector<float> mean(d.norm_dim()), sd(d.norm_dim());
  for (int i = 0; i < d.norm_dim(); ++i) mean[i] = 0.1f * i - 0.5f, sd[i] = 0.5f + 0.1f * i;
  m.set_normalization(mean.data(), sd.data());
  // the default init scaled up, so that gradients are not all tiny, yet no unit saturates
  // (a saturated loss is too large for its finite differences to resolve)
  auto& p = m.params();
  for (int id = 0; id < p.count(); ++id)
    if (!m.is_frozen(id))
      for (size_t i = 0; i < p.info(id).size; ++i) p.value(id)[i] *= 1.5;

  Fixture f = make_fixture(d, kinds, 5);
  const int K = int(f.bp.size());
  std::vector<LossTerms> terms(K);
  const double loss = m.loss_and_grad_eps(f.bp.data(), K, f.ep.data(), terms.data());
  ASSERT_TRUE(std::isfinite(loss));
  double sum = 0;
  for (auto& t : terms) sum += t.nll + d.beta * t.kl;
  EXPECT_NEAR(loss, sum / K, 1e-12);
  std::vector<double> g(p.grad(), p.grad() + p.size());

  const double h = 1e-5;
  auto central = [&](int id, size_t i, double step) {
    double* x = p.value(id) + i;
    const double x0 = *x;
    *x = x0 + step;
    const double lp = m.loss_and_grad_eps(f.bp.data(), K, f.ep.data(), nullptr, false);
    *x = x0 - step;
    const double lm = m.loss_and_grad_eps(f.bp.data(), K, f.ep.data(), nullptr, false);
    *x = x0;
    return (lp - lm) / (2 * step);
  };
  struct Entry {
    size_t i;
    double fd, an;
  };
  auto within = [](const Entry& e, double S) {
    return std::abs(e.fd - e.an) <= 1e-5 * std::max(std::abs(e.fd), std::abs(e.an)) + 1e-4 * S + 1e-12;
  };
  auto scale = [](const std::vector<Entry>& es) {
    double S = 0;
    for (const Entry& e : es) S = std::max(S, std::abs(e.fd));
    return S;
  };
  nn::Rng pick(7);
  int checked = 0, tensors = 0;
  for (int id = 0; id < p.count(); ++id) {
    const auto& info = p.info(id);
    if (m.is_frozen(id)) {
      for (size_t i = 0; i < info.size; ++i) EXPECT_EQ(g[info.offset + i], 0.0) << info.name << " must get no gradient";
      continue;
    }
    ++tensors;
    // every trained tensor reaches the loss (no exclusions): even vision.conv3.b, since a ReLU
    // sits between conv3 and the spatial softmax, which alone would be blind to a per-channel bias.
    const int n = int(std::min<size_t>(info.size, per_tensor));
    std::vector<Entry> es;
    for (int j = 0; j < n; ++j) {
      const size_t i = info.size <= size_t(per_tensor) ? size_t(j) : size_t(pick.next_u64() % info.size);
      es.push_back({i, central(id, i, h), g[info.offset + i]});
    }
    // a step across a ReLU kink (thousands of them in the vision net) spoils one difference: an
    // entry off tolerance is differenced again with 10x and 100x smaller steps, keeping the one
    // nearest the analytic value (each is an estimate of the true derivative; smaller steps have
    // more rounding). S is recomputed after each round, as a spoiled entry may have set it.
    std::vector<char> retried(es.size(), 0);
    for (bool again = true; again;) {
      again = false;
      const double S = scale(es);
      for (size_t j = 0; j < es.size(); ++j) {
        if (retried[j] || within(es[j], S)) continue;
        retried[j] = 1, again = true;
        for (double step : {h / 10, h / 100}) {
          const double fd = central(id, es[j].i, step);
          if (std::abs(fd - es[j].an) < std::abs(es[j].fd - es[j].an)) es[j].fd = fd;
        }
      }
    }
    const double S = scale(es);
    double max_an = 0;
    for (const Entry& e : es) {
      max_an = std::max(max_an, std::abs(e.an));
      EXPECT_TRUE(within(e, S)) << info.name << "[" << e.i << "]: finite difference " << e.fd << " vs analytic " << e.an
                                << " (tensor scale " << S << ")";
      ++checked;
    }
    // a tensor whose checked gradients are all zero, or whose analytic gradient is zeroed, would
    // otherwise pass on the absolute terms alone
    EXPECT_GT(S, 0.0) << info.name << ": every checked finite difference is zero";
    EXPECT_GT(max_an, 0.5 * S) << info.name << ": analytic gradients up to " << max_an
                               << " against finite differences up to " << S;
  }
  std::printf("loss %.6f: checked %d entries of %d tensors\n", loss, checked, tensors);
}

// single-threaded: the check is small, and spinning OpenMP threads on a busy machine are slow
class ModelGradcheck : public ::testing::Test {
 protected:
  void SetUp() override { omp_set_num_threads(1); }
};

TEST_F(ModelGradcheck, StateObsAllEncoders) {
  ModelDims d = tiny_dims(false);
  check_gradients(d, {GoalKind::kObs, GoalKind::kLangScratch, GoalKind::kLangPretrained, GoalKind::kTaskId}, 40);
}

TEST_F(ModelGradcheck, PixelObs) {
  ModelDims d = tiny_dims(true);
  d.has_goal[int(GoalKind::kLangPretrained)] = false;
  d.has_goal[int(GoalKind::kTaskId)] = false;
  check_gradients(d, {GoalKind::kObs, GoalKind::kLangScratch}, 16);
}

// model.action_residual: the means are shifted by the (constant) pose, so the same backward
// must still match the finite differences.
TEST_F(ModelGradcheck, ResidualActionMeans) {
  ModelDims d = tiny_dims(false);
  d.residual = true;
  for (int j = 0; j < kActionDim; ++j) d.res_a[j] = 0.7f + 0.1f * float(j), d.res_b[j] = 0.05f * float(j) - 0.2f;
  check_gradients(d, {GoalKind::kObs, GoalKind::kLangScratch, GoalKind::kLangPretrained, GoalKind::kTaskId}, 24);
}

// model.velocity_input: 8 more perception floats (data, no parameters) feed the posterior,
// prior, policy and goal encoder; pixel models backpropagate into the vision net past them.
// an option checked on the state model with every goal encoder and on the pixel model with the
// observation and scratch-language ones; `set` turns the option on in both.
template <class Set>
void check_state_and_pixels(Set set, int per_tensor_state) {
  ModelDims d = tiny_dims(false);
  set(d);
  check_gradients(d, {GoalKind::kObs, GoalKind::kLangScratch, GoalKind::kLangPretrained, GoalKind::kTaskId},
                  per_tensor_state);
  ModelDims p = tiny_dims(true);
  set(p);
  p.has_goal[int(GoalKind::kLangPretrained)] = false;
  p.has_goal[int(GoalKind::kTaskId)] = false;
  check_gradients(p, {GoalKind::kObs, GoalKind::kLangScratch}, 10);
}

TEST_F(ModelGradcheck, VelocityInputStateAndPixels) {
  check_state_and_pixels(
      [](ModelDims& d) {
        d.velocity = true;
        if (d.pixels) return;  // the residual head too, on the state model
        d.residual = true;
        for (int j = 0; j < kActionDim; ++j) d.res_a[j] = 0.9f, d.res_b[j] = 0.1f;
      },
      16);
}

// model.policy "mlp": policy_layers hidden ReLU layers over [perception, goal, plan] per frame
// replace the policy LSTM and its head; state and pixel perception.
TEST_F(ModelGradcheck, MlpPolicy) {
  check_state_and_pixels([](ModelDims& d) { d.policy_mlp = true; }, 24);
}

// model.prior_plan_share: the last round(share * B) rows (1 of the 3 here) act on a plan sampled
// from the prior, whose gradient reaches the prior's MLP and the goal encoders through the sample
// as well as through the KL.
TEST_F(ModelGradcheck, PriorPlanRows) {
  check_state_and_pixels([](ModelDims& d) { d.prior_plan_share = 0.4; }, 24);
}

TEST_F(ModelGradcheck, LossIgnoresPadding) {
  // frames past a sequence's length must not change the loss or its gradient (LSTM and MLP policy)
  for (bool mlp : {false, true}) {
    ModelDims d = tiny_dims(false);
    d.policy_mlp = mlp;
    ModelT<double> m(d, 1);
    Fixture f = make_fixture(d, {GoalKind::kObs, GoalKind::kLangScratch}, 9);
    const double before = m.loss_and_grad_eps(f.bp.data(), 2, f.ep.data(), nullptr, true);
    const std::vector<double> g0(m.params().grad(), m.params().grad() + m.params().size());
    for (auto& b : f.batches)
      for (int i = 0; i < b.B; ++i)
        for (int t = b.lengths[i]; t < b.T; ++t) {
          for (int j = 0; j < kStateDim; ++j) b.states[(size_t(i) * b.T + t) * kStateDim + j] = 1e3f;
          for (int a = 0; a < kActionDim; ++a) b.actions[(size_t(i) * b.T + t) * kActionDim + a] = 255;
        }
    const double after = m.loss_and_grad_eps(f.bp.data(), 2, f.ep.data(), nullptr, true);
    EXPECT_DOUBLE_EQ(before, after) << (mlp ? "mlp" : "lstm") << " policy";
    const std::vector<double> g1(m.params().grad(), m.params().grad() + m.params().size());
    EXPECT_EQ(g0, g1) << (mlp ? "mlp" : "lstm") << " policy";
  }
}

}  // namespace
}  // namespace mcil::model
