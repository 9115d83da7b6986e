// where episodes start (evaluator/episode.h start_episode, `mcil eval --starts neutral|after_task`):
// the neutral start of every reported figure, and the scene where the scripted skill of another
// task left it, arm included (our version of the paper's non-neutral starts, its Fig. 12; our
// demonstrations all start at the neutral pose); how the results file records the scheme.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "evaluator/benchmark.h"
#include "evaluator/episode.h"
#include "evaluator/results.h"
#include "proto/config.pb.h"
#include "sim/env.h"
#include "sim/tasks.h"

namespace mcil::eval {
namespace {

using sim::Task;
using State = std::array<float, sim::kStateDim>;

EpisodeSpec multi18(Task t, uint64_t seed, StartScheme starts) {
  EpisodeSpec e;
  e.kind = EpisodeKind::kMulti;
  e.tasks = {t};
  e.instructions = {"x"};
  e.seed = seed;
  e.starts = starts;
  e.skill_speed = 2.0f;  // the cpu config's play_speed
  return e;
}

struct Started {
  State state{};
  uint64_t agent_seed = 0;
  uint32_t lights = 0;
  Task before = static_cast<Task>(-1);  // set by start_episode under after_task only
};

Started start(sim::Env& env, const EpisodeSpec& e) {
  Started s;
  s.agent_seed = start_episode(env, e, &s.before);
  env.state(s.state.data());
  s.lights = env.lights();
  return s;
}

// was `u` done between the neutral scene and `after`? a button springs back, so its light (off
// in the neutral scene, toggled by the push: Env::lights bit 0 red, 1 blue, 2 green) tells; every
// other task's end condition still holds where its skill finished.
bool done_before(Task u, const State& neutral, const Started& after) {
  switch (u) {
    case Task::kPushRed:
      return after.lights & 1u;
    case Task::kPushBlue:
      return after.lights & 2u;
    case Task::kPushGreen:
      return after.lights & 4u;
    default:
      return sim::task_success(u, neutral.data(), after.state.data());
  }
}

std::unique_ptr<sim::Env> make_env() {
  return std::make_unique<sim::Env>(sim::Scene::load_default(), proto::SimConfig());
}

// how far the gripper is from the neutral pose (m)
float from_neutral(const State& s) {
  const auto& n = sim::neutral_pose();
  float d2 = 0;
  for (int i = 0; i < 3; ++i) d2 += (s[sim::kGripperPos + i] - n[i]) * (s[sim::kGripperPos + i] - n[i]);
  return std::sqrt(d2);
}

TEST(Starts, SchemeNamesRoundTripAndBadOnesAreNamed) {
  for (StartScheme s : {StartScheme::kNeutral, StartScheme::kAfterTask})
    EXPECT_EQ(start_scheme_from_name(start_scheme_name(s)), s);
  EXPECT_STREQ(start_scheme_name(StartScheme::kAfterTask), "after_task");
  try {
    start_scheme_from_name("demo");
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("neutral, after_task"), std::string::npos) << e.what();
  }
}

// for every task and a few seeds: the after-task start is reproducible (the same seed in a fresh
// Env and in one that ran other episodes before gives the same state, bit for bit), the agent
// seed is the neutral start's (the schemes compare pairwise), the episode's task is valid there,
// another task U valid in the neutral scene was done on the way (so the scene is where U's skill
// left it, not the neutral scene posed elsewhere), and the gripper is not at the neutral pose.
TEST(Starts, AfterTaskStartsAreReproducibleValidAndWhereAnotherTaskEnded) {
  auto env = make_env();
  int far = 0, n = 0;
  std::set<int> befores;
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const Task task = static_cast<Task>(t);
    for (uint64_t seed : {7ull, 1234567ull, 99ull}) {
      const std::string what = std::string(sim::task_name(task)) + " seed " + std::to_string(seed);
      const Started after = start(*env, multi18(task, seed, StartScheme::kAfterTask));
      auto fresh = make_env();
      const Started again = start(*fresh, multi18(task, seed, StartScheme::kAfterTask));
      const Started neutral = start(*env, multi18(task, seed, StartScheme::kNeutral));
      EXPECT_EQ(after.state, again.state) << what;
      EXPECT_EQ(after.before, again.before) << what;
      EXPECT_EQ(after.agent_seed, neutral.agent_seed) << what << ": the two schemes compare pairwise";
      EXPECT_TRUE(sim::task_valid(task, after.state.data())) << what << ": the episode's task at its start";
      ASSERT_GE(static_cast<int>(after.before), 0) << what << ": no task ran before";
      ASSERT_LT(static_cast<int>(after.before), sim::kNumTasks) << what;
      EXPECT_NE(after.before, task) << what;
      EXPECT_TRUE(sim::task_valid(after.before, neutral.state.data()))
          << what << ": " << sim::task_name(after.before) << " was valid in the neutral scene";
      EXPECT_TRUE(done_before(after.before, neutral.state, after))
          << what << ": " << sim::task_name(after.before) << " was done between the neutral scene and the start";
      EXPECT_EQ(after.lights, again.lights) << what;
      EXPECT_EQ(neutral.lights, 0u) << what;
      EXPECT_EQ(neutral.before, static_cast<Task>(-1)) << what << ": the neutral scheme runs nothing first";
      EXPECT_NEAR(from_neutral(neutral.state), 0.0f, 1e-4f) << what;
      befores.insert(static_cast<int>(after.before));
      far += from_neutral(after.state) > 0.03f;
      ++n;
    }
    EXPECT_NE(start(*env, multi18(task, 7, StartScheme::kAfterTask)).state,
              start(*env, multi18(task, 8, StartScheme::kAfterTask)).state)
        << sim::task_name(task) << ": another episode seed, another start";
  }
  // the arm is wherever the skill left it: more than 3 cm from the neutral pose (nearly) always
  EXPECT_GE(far, n * 9 / 10) << far << " of " << n << " starts more than 3 cm from the neutral pose";
  EXPECT_GE(befores.size(), 8u) << "the task run first is drawn among the valid ones";
}

// the neutral scheme is what run_episode always did: the sampled scene, loaded with reset_to,
// whatever the Env did before (here an after-task start, which moves the arm).
TEST(Starts, NeutralStartIsTheSampledValidSceneWhateverCameBefore) {
  auto env = make_env();
  const EpisodeSpec e = multi18(Task::kOpenDrawer, 42, StartScheme::kNeutral);
  sim::Rng rng(e.seed);
  float want[sim::kStateDim], got[sim::kStateDim];
  sim::sample_valid_start(e.tasks[0], rng, want);
  const uint64_t agent_seed = rng();
  auto ref = make_env();
  ref->reset_to(want);
  ref->state(want);
  start(*env, multi18(Task::kOpenDrawer, 42, StartScheme::kAfterTask));
  EXPECT_EQ(start_episode(*env, e), agent_seed);
  env->state(got);
  EXPECT_TRUE(std::equal(want, want + sim::kStateDim, got));
  EXPECT_EQ(env->lights(), 0u);
}

TEST(Starts, AfterTaskStartsAreForMulti18Only) {
  auto env = make_env();
  EpisodeSpec chain = multi18(Task::kOpenDrawer, 3, StartScheme::kAfterTask);
  chain.kind = EpisodeKind::kChain;
  chain.tasks = {Task::kOpenDrawer, Task::kCloseDrawer};
  chain.instructions = {"a", "b"};
  EXPECT_THROW(start_episode(*env, chain), std::invalid_argument);
  chain.starts = StartScheme::kNeutral;
  EXPECT_NO_THROW(start_episode(*env, chain));
}

// the scripted oracle from after-task starts: every episode's task is valid at its start, and
// the episodes mostly succeed, as from neutral ones (the skills plan from the state they find).
TEST(Starts, TheOracleSolvesMulti18FromAfterTaskStarts) {
  auto env = make_env();
  BenchmarkOptions bo;
  bo.episodes_per_task = 1;
  std::vector<EpisodeSpec> work = make_work_list(bo, load_instructions("test"));
  auto agent = make_scripted_agent(2.0f);
  std::vector<StageResult> st;
  int ok = 0;
  for (auto& e : work) {
    e.starts = StartScheme::kAfterTask;
    e.skill_speed = 2.0f;
    run_episode(*env, *agent, e, {}, st);
    ASSERT_EQ(st.size(), 1u);
    EXPECT_TRUE(st[0].valid) << sim::task_name(e.tasks[0]);
    ok += st[0].success;
  }
  EXPECT_GE(ok, int(0.8 * work.size())) << ok << "/" << work.size();
}

// the results file: "starts" only when not neutral, read back; part of what tells tables apart;
// the standard table refuses episodes that did not start neutral.
TEST(Starts, ResultsRecordTheSchemeAndKeepTheTablesApart) {
  std::vector<StageResult> st(1);
  st[0].attempted = st[0].valid = st[0].success = true;
  st[0].steps = 50;
  EpisodeSpec e = multi18(Task::kPushRed, 5, StartScheme::kNeutral);
  e.instruction_set = "test";
  e.eval_seed = 100;
  const EpisodeRecord neutral = make_record(e, st, Method::kScripted, 0, "scripted", 0);
  e.starts = StartScheme::kAfterTask;
  const EpisodeRecord after = make_record(e, st, Method::kScripted, 0, "scripted", 0);
  const std::string nl = record_to_json(neutral), al = record_to_json(after);
  EXPECT_EQ(nl.find("\"starts\""), std::string::npos) << nl;
  EXPECT_NE(al.find("\"starts\":\"after_task\""), std::string::npos) << al;
  EXPECT_EQ(record_from_json(nl, "t:1").starts, "neutral");
  EXPECT_EQ(record_from_json(al, "t:2").starts, "after_task");
  try {
    std::string bad = al;
    bad.replace(bad.find("after_task"), 10, "correlated");
    record_from_json(bad, "f.jsonl:7");
    FAIL() << "an unknown scheme was read";
  } catch (const std::runtime_error& ex) {
    EXPECT_NE(std::string(ex.what()).find("f.jsonl:7"), std::string::npos) << ex.what();
    EXPECT_NE(std::string(ex.what()).find("neutral, after_task"), std::string::npos) << ex.what();
  }
  const auto sums = summarize({neutral, after, neutral});
  ASSERT_EQ(sums.size(), 2u) << "one table per start scheme";
  EXPECT_EQ(sums[0].starts, "neutral");
  EXPECT_EQ(sums[0].tasks.at("push_red").n, 2);
  EXPECT_EQ(sums[1].starts, "after_task");
  EXPECT_NE(format_table(sums[1]).find("starts after_task"), std::string::npos) << format_table(sums[1]);
  EXPECT_EQ(format_table(sums[0]).find("starts"), std::string::npos) << format_table(sums[0]);
  EXPECT_NO_THROW(standard_rows({neutral}));
  try {
    standard_rows({neutral, after});
    FAIL() << "the standard table took after_task starts";
  } catch (const std::runtime_error& ex) {
    EXPECT_NE(std::string(ex.what()).find("after_task"), std::string::npos) << ex.what();
  }
}

}  // namespace
}  // namespace mcil::eval
