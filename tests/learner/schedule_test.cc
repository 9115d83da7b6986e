// train.lr_decay_steps / train.lr_final: the learning rate of each update.
#include <gtest/gtest.h>

#include "learner/learn.h"
#include "proto/config.h"

using namespace mcil;

TEST(LrSchedule, ConstantWithoutDecay) {
  proto::Config c = load_config("cpu", {"train.lr_decay_steps=0"});
  const auto& t = c.train();
  for (int64_t s : {int64_t(0), t.steps() / 2, t.steps() - 1}) EXPECT_DOUBLE_EQ(learner::scheduled_lr(t, s), t.lr());
}

TEST(LrSchedule, CosineOverTheLastStepsDownToTheFinalFraction) {
  proto::Config c = load_config("cpu", {"train.steps=1000", "train.lr=1e-3", "train.lr_decay_steps=400",
                                        "train.lr_final=0.05"});
  const auto& t = c.train();
  const double tol = 1e-6 * 1e-3;  // the config's floats
  EXPECT_NEAR(learner::scheduled_lr(t, 0), 1e-3, tol);
  EXPECT_NEAR(learner::scheduled_lr(t, 599), 1e-3, tol);
  EXPECT_NEAR(learner::scheduled_lr(t, 600), 1e-3, tol);                 // the decay starts here
  EXPECT_NEAR(learner::scheduled_lr(t, 800), 0.5 * (1e-3 + 5e-5), tol);  // half way: the mean
  EXPECT_NEAR(learner::scheduled_lr(t, 1000), 5e-5, tol);                // at train.steps
  EXPECT_NEAR(learner::scheduled_lr(t, 5000), 5e-5, tol);                // beyond it (resumed longer)
  EXPECT_LT(learner::scheduled_lr(t, 601), learner::scheduled_lr(t, 600));
  double prev = 1;
  for (int64_t s = 600; s <= 1000; ++s) {  // never rises
    const double lr = learner::scheduled_lr(t, s);
    EXPECT_LE(lr, prev) << "step " << s;
    prev = lr;
  }
}

TEST(LrSchedule, TheCpuConfigsDecayInsideTheirSteps) {
  for (const char* name : {"cpu", "transfer", "langbc", "restricted"}) {
    proto::Config c = load_config(name);
    const auto& t = c.train();
    EXPECT_GT(t.lr_decay_steps(), 0) << name;
    EXPECT_LT(learner::scheduled_lr(t, t.steps()), 0.1 * t.lr()) << name;
    EXPECT_DOUBLE_EQ(learner::scheduled_lr(t, 0), t.lr()) << name;
  }
}
