// train.lr_decay_share / train.lr_final: the learning rate of each update.
#include <gtest/gtest.h>

#include "learner/learn.h"
#include "proto/config.h"

using namespace mcil;

TEST(LrSchedule, ConstantWithoutDecay) {
  proto::Config c = load_config("cpu", {"train.lr_decay_share=0"});
  const auto& t = c.train();
  for (int64_t s : {int64_t(0), t.steps() / 2, t.steps() - 1}) EXPECT_DOUBLE_EQ(learner::scheduled_lr(t, s), t.lr());
}

TEST(LrSchedule, CosineOverTheLastShareDownToTheFinalFraction) {
  proto::Config c = load_config("cpu", {"train.steps=1000", "train.lr=1e-3", "train.lr_decay_share=0.4",
                                        "train.lr_final=0.05"});
  const auto& t = c.train();
  const double tol = 1e-6 * 1e-3;  // the config's floats
  EXPECT_NEAR(learner::scheduled_lr(t, 0), 1e-3, tol);
  EXPECT_NEAR(learner::scheduled_lr(t, 599), 1e-3, tol);
  EXPECT_NEAR(learner::scheduled_lr(t, 600), 1e-3, tol);                 // the decay starts here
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
  proto::Config c = load_config("cpu", {"train.steps=1000", "train.lr=1e-3", "train.lr_decay_share=0.4",
                                        "train.lr_final=0.05"});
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
