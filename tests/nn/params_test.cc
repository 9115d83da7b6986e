// Params registry, deterministic init, clipping and Adam.
#include "nn/params.h"

#include <gtest/gtest.h>

#include <cmath>

#include "nn/threads.h"

namespace mcil::nn {
namespace {

TEST(Params, ContiguousAlignedOffsets) {
  Params p;
  int a = p.add("a", {3, 5}, Init::fan_in(5));
  int b = p.add("b", {7});
  int c = p.add("c", {2, 2, 2}, Init::constant(0.5));
  p.allocate();
  EXPECT_EQ(p.info(a).offset, 0u);
  EXPECT_EQ(p.info(b).offset, 16u);
  EXPECT_EQ(p.info(c).offset, 32u);
  EXPECT_EQ(p.size(), 48u);
  EXPECT_EQ(p.num_elements(), 15u + 7u + 8u);
  EXPECT_EQ(p.value(c), p.value() + 32);
  EXPECT_EQ(p.grad(b), p.grad() + 16);
  EXPECT_EQ(p.id("b"), b);
  EXPECT_EQ(p.find("zz"), -1);
  EXPECT_THROW(p.id("zz"), std::out_of_range);
  EXPECT_THROW(p.add("d", {1}), std::invalid_argument);  // after allocate
  EXPECT_EQ(p.summary(), "3 tensors, 30 parameters");
}

TEST(Params, RejectsBadRegistrations) {
  Params p;
  p.add("w", {2});
  EXPECT_THROW(p.add("w", {3}), std::invalid_argument);
  EXPECT_THROW(p.add("", {3}), std::invalid_argument);
  EXPECT_THROW(p.add("x", {3, 0}), std::invalid_argument);
  EXPECT_THROW(p.add("y", {}), std::invalid_argument);
  EXPECT_THROW(p.init(1), std::invalid_argument);  // before allocate
}

TEST(Params, InitIsDeterministicPerNameAndFollowsScheme) {
  auto make = [](uint64_t seed, bool swapped) {
    auto p = std::make_unique<Params>();
    if (swapped) p->add("extra", {10}, Init::normal(1));
    p->add("w", {64, 32}, Init::fan_in(32));
    p->add("b", {64}, Init::constant(1.0));
    p->add("n", {1000}, Init::normal(0.1));
    p->add("z", {5}, Init::zeros());
    p->allocate();
    p->init(seed);
    return p;
  };
  auto p1 = make(7, false), p2 = make(7, false), p3 = make(8, false), p4 = make(7, true);
  const int w = p1->id("w"), n = p1->id("n");
  int same = 0, diff = 0;
  for (size_t i = 0; i < 64 * 32; i++) {
    same += p1->value(w)[i] == p2->value(w)[i];
    diff += p1->value(w)[i] != p3->value(w)[i];
    EXPECT_EQ(p1->value(w)[i], p4->value(p4->id("w"))[i]);  // registration order does not matter
    EXPECT_LE(std::abs(p1->value(w)[i]), 1.0 / std::sqrt(32.0));
  }
  EXPECT_EQ(same, 64 * 32);
  EXPECT_GT(diff, 64 * 32 - 5);
  EXPECT_EQ(p1->value(p1->id("b"))[63], 1.0f);
  EXPECT_EQ(p1->value(p1->id("z"))[4], 0.0f);
  double s2 = 0;
  for (int i = 0; i < 1000; i++) s2 += double(p1->value(n)[i]) * p1->value(n)[i];
  EXPECT_NEAR(std::sqrt(s2 / 1000), 0.1, 0.01);
  // uniform spread: some values near the bound
  float mx = 0;
  for (size_t i = 0; i < 64 * 32; i++) mx = std::max(mx, std::abs(p1->value(w)[i]));
  EXPECT_GT(mx, 0.95 / std::sqrt(32.0));
}

TEST(Params, ZeroGradClearsEverything) {
  Params p;
  p.add("a", {3});
  p.allocate();
  for (size_t i = 0; i < p.size(); i++) p.grad()[i] = 1;
  p.zero_grad();
  for (size_t i = 0; i < p.size(); i++) EXPECT_EQ(p.grad()[i], 0.0f);
}

TEST(Rng, ReproducibleStateAndRanges) {
  Rng a(42), b(42);
  for (int i = 0; i < 5; i++) EXPECT_EQ(a.next_u64(), b.next_u64());
  a.normal();  // leaves a cached value
  auto st = a.state();
  double x1 = a.normal(), x2 = a.uniform();
  Rng c;
  c.set_state(st);
  EXPECT_EQ(c.normal(), x1);
  EXPECT_EQ(c.uniform(), x2);
  EXPECT_THROW(c.set_state({1, 2}), std::invalid_argument);
  double lo = 1, hi = 0;
  for (int i = 0; i < 100000; i++) {
    double u = a.uniform();
    lo = std::min(lo, u), hi = std::max(hi, u);
  }
  EXPECT_GT(lo, 0.0);
  EXPECT_LT(hi, 1.0);
  EXPECT_LT(lo, 1e-3);
  EXPECT_GT(hi, 1 - 1e-3);
}

TEST(Clip, ScalesToMaxNormOnlyWhenAbove) {
  std::vector<float> g = {3, 4, 0, 0};  // norm 5
  EXPECT_NEAR(clip_grad_norm(g.data(), g.size(), 10.0), 5.0, 1e-6);
  EXPECT_EQ(g[0], 3.0f);
  EXPECT_NEAR(clip_grad_norm(g.data(), g.size(), 1.0), 5.0, 1e-6);
  // PyTorch: coef = max_norm / (norm + 1e-6)
  EXPECT_NEAR(g[0], 3.0 / (5.0 + 1e-6), 1e-7);
  EXPECT_NEAR(g[1], 4.0 / (5.0 + 1e-6), 1e-7);
  EXPECT_NEAR(grad_norm(g.data(), g.size()), 1.0, 1e-6);
  std::vector<float> h = {30, 40};
  EXPECT_NEAR(clip_grad_norm(h.data(), h.size(), 0.0), 50.0, 1e-5);  // disabled
  EXPECT_EQ(h[0], 30.0f);
}

TEST(Adam, MatchesHandComputedSteps) {
  // by hand, lr 2e-4, b1 0.9, b2 0.999, eps 1e-8, p0 = 1:
  //   t=1, g=0.5:  m=0.05, v=0.00025, m^=0.5, v^=0.25 → p = 1 - 2e-4*0.5/(0.5+1e-8) = 0.999800000004
  //   t=2, g=-1:   m=-0.055, v=0.00124975, m^=-0.055/0.19, v^=0.00124975/0.001999
  //                → p = 0.9998732207084812
  AdamT<double> opt(1);
  double p = 1.0, g = 0.5;
  opt.step(&p, &g);
  EXPECT_NEAR(p, 0.999800000004, 1e-15);
  EXPECT_NEAR(opt.m()[0], 0.05, 1e-15);
  EXPECT_NEAR(opt.v()[0], 0.00025, 1e-15);
  g = -1.0;
  opt.step(&p, &g);
  EXPECT_NEAR(p, 0.9998732207084812, 1e-15);
  EXPECT_EQ(opt.t(), 2);
  // float version, defaults as documented
  Adam f(3);
  EXPECT_FLOAT_EQ(f.config().lr, 2e-4f);
  EXPECT_FLOAT_EQ(f.config().beta1, 0.9f);
  EXPECT_FLOAT_EQ(f.config().beta2, 0.999f);
  EXPECT_FLOAT_EQ(f.config().eps, 1e-8f);
  float pf[3] = {1, 1, 1}, gf[3] = {0.5f, -2.f, 0.f};
  f.step(pf, gf);
  EXPECT_NEAR(pf[0], 1 - 2e-4, 1e-7);  // first step moves by lr * sign(g)
  EXPECT_NEAR(pf[1], 1 + 2e-4, 1e-7);
  EXPECT_EQ(pf[2], 1.0f);
}

TEST(Adam, MinimisesAQuadratic) {
  AdamT<double> opt(2, {.lr = 0.05});
  double p[2] = {3, -2}, g[2];
  for (int i = 0; i < 2000; i++) {
    g[0] = 2 * (p[0] - 1), g[1] = 2 * (p[1] + 0.5);
    opt.step(p, g);
  }
  EXPECT_NEAR(p[0], 1, 1e-3);
  EXPECT_NEAR(p[1], -0.5, 1e-3);
}

TEST(Threads, SetAndRestore) {
  set_threads(1);
  EXPECT_EQ(threads(), 1);
  set_threads(2);
  EXPECT_EQ(threads(), 2);
  set_threads(0);
  EXPECT_GE(threads(), 1);
}

}  // namespace
}  // namespace mcil::nn
