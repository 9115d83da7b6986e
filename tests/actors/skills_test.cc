// every scripted skill solves its task from every start of the documented table; demos are
// deterministic. (the table is `mcil skills --starts 50`, sim/README.md "Scripted skills".)
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

#include "actors/play_agent.h"

namespace mcil::actors {
namespace {

// the starts of `mcil skills --seed S`: start i of task k uses seed S * 1000003 + k * 10007 + i
// (actors/skills_cmd.cc). sim/README.md reports 100.0% of seed 1's 900 starts (50 per task) at
// collect.play_speed 1 and at 2 (the default), and of seed 2's at speed 1, where at speed 2 one
// sweep start fails (kKnownFailures); docs/learning.md finding 26 360/360 of the first 20 per task
// at 1, 1.5 and 2; README: "18 skills at 100% over 50 starts each".
constexpr int kTableStarts = 50;
uint64_t table_start(uint64_t table_seed, sim::Task task, int i) {
  return table_seed * 1000003ull + static_cast<uint64_t>(task) * 10007ull + static_cast<uint64_t>(i);
}

// the one start of both tables at both speeds that fails (sweep, table seed 2, speed 2; found
// 2026-12-25, sim/README.md). a known failure that starts to succeed fails the test too, so that
// the docs are updated.
struct KnownFailure {
  sim::Task task;
  float speed;
  uint64_t seed;
};
constexpr KnownFailure kKnownFailures[] = {{sim::Task::kSweep, 2.0f, 2150124}};
bool known_failure(sim::Task task, float speed, uint64_t seed) {
  for (const KnownFailure& k : kKnownFailures)
    if (k.task == task && k.speed == speed && k.seed == seed) return true;
  return false;
}

class SkillTest : public ::testing::TestWithParam<int> {};

// demos are deterministic (Demo.SameSeedSameEpisodeBitForBit), so "100%" means every start: a
// single miss fails (this used to accept 3 of 4 seeds).
TEST_P(SkillTest, SolvesItsTaskFromValidStarts) {
  const sim::Task task = static_cast<sim::Task>(GetParam());
  proto::SimConfig cfg;  // the defaults are the cpu config's sim settings `mcil skills` ran with
  sim::Env env(sim::Scene::load(cfg), cfg);
  std::vector<float> states, actions;
  for (const uint64_t table_seed : {1ull, 2ull}) {
    for (const float speed : {1.0f, 2.0f}) {
      int ok = 0, expected = kTableStarts;
      std::string failed;
      for (int i = 0; i < kTableStarts; ++i) {
        const uint64_t seed = table_start(table_seed, task, i);
        const bool s = run_demo(env, task, seed, states, actions, speed);
        const bool known = known_failure(task, speed, seed);
        expected -= known ? 1 : 0;
        if (known) {
          EXPECT_FALSE(s) << "the known failure from seed " << seed << " succeeds now: update sim/README.md";
        }
        ok += s && !known;
        if (!s && !known) failed += " " + std::to_string(seed);
        EXPECT_EQ(states.size() / sim::kStateDim, actions.size() / sim::kActionDim);
        EXPECT_GT(actions.size(), 0u);
        EXPECT_LE(actions.size() / sim::kActionDim, 300u);
      }
      EXPECT_EQ(ok, expected) << sim::task_name(task) << " (table seed " << table_seed << ") at speed " << speed
                              << " failed from seed(s)" << failed;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(AllTasks, SkillTest, ::testing::Range(0, sim::kNumTasks),
                         [](const ::testing::TestParamInfo<int>& i) {
                           return std::string(sim::task_name(static_cast<sim::Task>(i.param)));
                         });

TEST(Demo, SameSeedSameEpisodeBitForBit) {
  proto::SimConfig cfg;
  auto scene = sim::Scene::load(cfg);
  sim::Env e1(scene, cfg), e2(scene, cfg);
  std::vector<float> s1, a1, s2, a2;
  run_demo(e1, sim::Task::kPutInShelf, 99, s1, a1);
  run_demo(e2, sim::Task::kPutInShelf, 99, s2, a2);
  ASSERT_EQ(s1.size(), s2.size());
  ASSERT_EQ(a1.size(), a2.size());
  EXPECT_EQ(0, std::memcmp(s1.data(), s2.data(), s1.size() * sizeof(float)));
  EXPECT_EQ(0, std::memcmp(a1.data(), a2.data(), a1.size() * sizeof(float)));
  std::vector<float> s3, a3;
  run_demo(e1, sim::Task::kPutInShelf, 100, s3, a3);
  EXPECT_NE(s1, s3) << "another seed should give another episode";
}

TEST(Skills, ActionsStayInsideTheBoundsAndMoveSmoothly) {
  proto::SimConfig cfg;
  sim::Env env(sim::Scene::load(cfg), cfg);
  std::vector<float> states, actions;
  const sim::ActionBounds& b = sim::action_bounds();
  for (int i = 0; i < sim::kNumTasks; ++i) {
    run_demo(env, static_cast<sim::Task>(i), 500 + i, states, actions);
    const size_t T = actions.size() / sim::kActionDim;
    for (size_t t = 0; t < T; ++t) {
      const float* a = &actions[t * sim::kActionDim];
      for (int d = 0; d < sim::kActionDim; ++d) {
        EXPECT_GE(a[d], b.lo[d]);
        EXPECT_LE(a[d], b.hi[d]);
      }
      if (t == 0) continue;
      const float* p = a - sim::kActionDim;
      // no chattering: the position target moves at most 2 cm per step.
      for (int d = 0; d < 3; ++d) EXPECT_LE(std::abs(a[d] - p[d]), 0.02f) << sim::task_name(static_cast<sim::Task>(i));
    }
  }
}

// collect.play_speed: a faster tempo shortens the long block tasks and still solves them.
TEST(Skills, FasterTempoShortensTheLongTasksAndStillSolvesThem) {
  proto::SimConfig cfg;
  sim::Env env(sim::Scene::load(cfg), cfg);
  std::vector<float> states, actions;
  for (sim::Task task : {sim::Task::kGraspLift, sim::Task::kPutInShelf, sim::Task::kSweep, sim::Task::kPullOutShelf}) {
    size_t steps_1 = 0, steps_fast = 0;
    int ok_fast = 0;
    // starts of the seed-1 table, which docs/learning.md finding 26 measured at 1.5 too (all succeed)
    for (int k = 0; k < 4; ++k) {
      run_demo(env, task, table_start(1, task, k), states, actions, 1.0f);
      steps_1 += actions.size() / sim::kActionDim;
      ok_fast += run_demo(env, task, table_start(1, task, k), states, actions, 1.5f);
      steps_fast += actions.size() / sim::kActionDim;
    }
    EXPECT_EQ(ok_fast, 4) << sim::task_name(task) << ": every start succeeds at speed 1.5 too";
    EXPECT_LT(steps_fast, 0.85 * steps_1) << sim::task_name(task);
  }
  // the gripper fiddle (kind 4) moves only fingers and yaw: their rates scale too.
  auto fiddle_steps = [&](float speed) {
    env.reset(3);
    float st[sim::kStateDim], a[sim::kActionDim];
    env.state(st);
    auto m = make_motion(4, 5, st, speed);
    int t = 0;
    for (; t < 400; ++t) {
      env.state(st);
      if (!m->act(st, a)) break;
      env.step(a);
    }
    return t;
  };
  EXPECT_LT(fiddle_steps(2.0f), 0.8 * fiddle_steps(1.0f));
  float s[sim::kStateDim] = {};
  EXPECT_THROW(make_skill(sim::Task::kKnock, 1, 0.0f), std::invalid_argument);
  EXPECT_THROW(make_skill(sim::Task::kKnock, 1, kMaxSpeed * 1.01f), std::invalid_argument);
  EXPECT_THROW(make_motion(0, 1, s, std::nanf("")), std::invalid_argument);
}

TEST(Skills, MotionsRunAndFinish) {
  proto::SimConfig cfg;
  sim::Env env(sim::Scene::load(cfg), cfg);
  float s[sim::kStateDim], a[sim::kActionDim];
  for (int kind = 0; kind < kNumMotions; ++kind) {
    env.reset(kind);
    env.state(s);
    auto m = make_motion(kind, 3, s);
    int t = 0;
    for (; t < 400; ++t) {
      env.state(s);
      if (!m->act(s, a)) break;
      env.step(a);
    }
    EXPECT_LT(t, 400) << motion_name(kind);
    EXPECT_GT(t, 0) << motion_name(kind);
  }
  EXPECT_THROW(make_motion(kNumMotions, 1, s), std::invalid_argument);
}

}  // namespace
}  // namespace mcil::actors
