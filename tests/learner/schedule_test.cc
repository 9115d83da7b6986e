// train.lr_decay_share / train.lr_final: the learning rate of each update.
#include <gtest/gtest.h>

#include <vector>

#include "learner/learn.h"
#include "proto/config.h"

using namespace mcil;

TEST(LrSchedule, ConstantWithoutDecay) {
  proto::Config c = load_config("cpu", {"train.lr_decay_share=0"});
  const auto& t = c.train();
  for (int64_t s : {int64_t(0), t.steps() / 2, t.steps() - 1}) EXPECT_DOUBLE_EQ(learner::scheduled_lr(t, s), t.lr());
}

TEST(LrSchedule, CosineOverTheLastShareDownToTheFinalFraction) {
  proto::Config c =
      load_config("cpu", {"train.steps=1000", "train.lr=1e-3", "train.lr_decay_share=0.4", "train.lr_final=0.05"});
  const auto& t = c.train();
  const double tol = 1e-6 * 1e-3;  // the config's floats
  EXPECT_NEAR(learner::scheduled_lr(t, 0), 1e-3, tol);
  EXPECT_NEAR(learner::scheduled_lr(t, 599), 1e-3, tol);
  EXPECT_NEAR(learner::scheduled_lr(t, 600), 1e-3, tol);  // the decay starts here
  EXPECT_LT(learner::scheduled_lr(t, 601), learner::scheduled_lr(t, 600));
  EXPECT_NEAR(learner::scheduled_lr(t, 800), 0.5 * (1e-3 + 5e-5), tol);  // half way: the mean
  EXPECT_NEAR(learner::scheduled_lr(t, 1000), 5e-5, tol);                // at train.steps
  EXPECT_NEAR(learner::scheduled_lr(t, 5000), 5e-5, tol);                // beyond it (resumed longer)
  double prev = 1;
  for (int64_t s = 600; s <= 1000; ++s) {  // never rises
    const double lr = learner::scheduled_lr(t, s);
    EXPECT_LE(lr, prev) << "step " << s;
    prev = lr;
  }
}

// a wall-time budget that will stop the run at step 500 of 1,000: the same share of [0, 500)
// decays, and the lr is at its floor by step 500; an end beyond train.steps changes nothing.
TEST(LrSchedule, AnEarlierEndStepCompressesTheDecay) {
  proto::Config c =
      load_config("cpu", {"train.steps=1000", "train.lr=1e-3", "train.lr_decay_share=0.4", "train.lr_final=0.05"});
  const auto& t = c.train();
  const double tol = 1e-6 * 1e-3;
  EXPECT_NEAR(learner::scheduled_lr(t, 300, 500), 1e-3, tol);
  EXPECT_NEAR(learner::scheduled_lr(t, 400, 500), 0.5 * (1e-3 + 5e-5), tol);
  EXPECT_NEAR(learner::scheduled_lr(t, 500, 500), 5e-5, tol);
  for (int64_t s : {0, 700, 800, 1000}) EXPECT_EQ(learner::scheduled_lr(t, s, 5000), learner::scheduled_lr(t, s));
}

TEST(LrSchedule, TheCpuConfigsDecay) {
  for (const char* name : {"cpu", "transfer", "langbc", "restricted", "lfp", "mcil"}) {
    proto::Config c = load_config(name);
    const auto& t = c.train();
    EXPECT_GT(t.lr_decay_share(), 0) << name;
    EXPECT_LT(learner::scheduled_lr(t, t.steps()), 0.1 * t.lr()) << name;
    EXPECT_DOUBLE_EQ(learner::scheduled_lr(t, 0), t.lr()) << name;
  }
}

// train.ema_decay: the running average's decay warms up as (1 + t) / (10 + t) (the first update
// weighs the new parameters 9/11, not 1 - decay), reaches `decay` and stays there; an update moves
// each value that share of the way to the parameters.
TEST(ParameterAverage, DecayWarmsUpThenHoldsAndTheUpdateIsAConvexStep) {
  EXPECT_DOUBLE_EQ(learner::average_decay(0.999, 1), 2.0 / 11.0);
  EXPECT_DOUBLE_EQ(learner::average_decay(0.999, 100), 101.0 / 110.0);
  EXPECT_DOUBLE_EQ(learner::average_decay(0.999, 100000), 0.999);
  EXPECT_DOUBLE_EQ(learner::average_decay(0.9, 80), 0.9);  // (1 + 80) / 90 = 0.9: the warm-up ends
  for (int64_t t = 1; t < 20000; t += 7)
    EXPECT_LE(learner::average_decay(0.999, t), learner::average_decay(0.999, t + 7));

  std::vector<float> avg = {1.f, -2.f, 0.f, 4.f}, p = {3.f, -2.f, 1.f, 0.f};
  learner::update_average(avg.data(), p.data(), avg.size(), 0.5, 1000);
  EXPECT_EQ(avg, (std::vector<float>{2.f, -2.f, 0.5f, 2.f}));
  // a constant parameter is a fixed point; averaging converges to it
  std::vector<float> a2 = {0.f}, c = {1.f};
  for (int64_t t = 1; t <= 5000; ++t) learner::update_average(a2.data(), c.data(), 1, 0.99, t);
  EXPECT_NEAR(a2[0], 1.f, 1e-6);
}
