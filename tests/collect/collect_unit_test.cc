#include <gtest/gtest.h>

#include <set>

#include "actors/collect/collect.h"
#include "actors/collect/events.h"
#include "proto/config.h"
#include "sim/env.h"
#include "sim/tasks.h"

namespace mcil::collect {
namespace {

TEST(Plan, PlayFramesSplitOverActorsAndShards) {
  proto::Config cfg = load_config("cpu", {"collect.hours=0.01", "collect.actors=3", "collect.shard_steps=100"});
  const auto plan = plan_collection(cfg.collect(), cfg.sim());
  const int64_t total = int64_t(0.01 * 3600 * cfg.sim().control_hz() + 0.5);  // 1080
  int64_t sum = 0;
  std::set<std::string> names;
  std::map<int, int64_t> per_actor;
  for (const auto& j : plan) {
    EXPECT_FALSE(j.demos);
    EXPECT_GT(j.frames, 0);
    EXPECT_LE(j.frames, 100);
    sum += j.frames;
    per_actor[j.actor] += j.frames;
    EXPECT_TRUE(names.insert(j.name).second) << j.name;
  }
  EXPECT_EQ(sum, total);
  ASSERT_EQ(per_actor.size(), 3u);
  for (auto& [a, n] : per_actor) EXPECT_NEAR(double(n), total / 3.0, 1.0);
  EXPECT_EQ(plan.front().name, "play-a000-00000.shard");
  // the plan is a function of the config alone
  const auto again = plan_collection(cfg.collect(), cfg.sim());
  ASSERT_EQ(again.size(), plan.size());
  for (size_t i = 0; i < plan.size(); ++i) EXPECT_EQ(again[i].name, plan[i].name);
}

TEST(Plan, DemosCoverEveryTaskInShards) {
  proto::Config cfg = load_config("cpu", {"collect.mode=demos", "collect.demos_per_task=30", "collect.actors=4"});
  const auto plan = plan_collection(cfg.collect(), cfg.sim());
  std::map<int, int> demos;
  std::set<int> actors;
  for (const auto& j : plan) {
    EXPECT_TRUE(j.demos);
    EXPECT_LE(j.demo_count, kDemosPerShard);
    demos[j.task] += j.demo_count;
    actors.insert(j.actor);
  }
  ASSERT_EQ(demos.size(), size_t(sim::kNumTasks));
  for (auto& [t, n] : demos) EXPECT_EQ(n, 30) << sim::task_name(sim::Task(t));
  EXPECT_EQ(actors.size(), 4u);
  EXPECT_EQ(plan.size(), size_t(2 * sim::kNumTasks));
}

TEST(Plan, MismatchNamesTheField) {
  proto::Config a = load_config("cpu", {"collect.seed=3"});
  proto::Config b = load_config("cpu", {"collect.seed=4"});
  proto::ShardHeader h;
  *h.mutable_collect() = plan_identity(a.collect());
  *h.mutable_sim() = a.sim();
  EXPECT_EQ(plan_mismatch(h, a.collect(), a.sim()), "");
  const std::string why = plan_mismatch(h, b.collect(), b.sim());
  EXPECT_NE(why.find("seed"), std::string::npos) << why;
  proto::Config c = load_config("cpu", {"collect.seed=3", "collect.out_dir=elsewhere"});
  EXPECT_EQ(plan_mismatch(h, c.collect(), c.sim()), "") << "the directory is not part of the plan";
  proto::Config d = load_config("cpu", {"collect.seed=3", "sim.pixels=true"});
  EXPECT_NE(plan_mismatch(h, d.collect(), d.sim()).find("pixels"), std::string::npos);
}

// collect.play_speed joined the plan later: a shard written before (no such field) is play at
// speed 1, and play at another speed is not.
TEST(Plan, ShardsWithoutPlaySpeedArePlayAtSpeedOne) {
  proto::Config old_cfg = load_config("cpu", {"collect.seed=3"});
  old_cfg.mutable_collect()->clear_play_speed();
  proto::ShardHeader h;
  *h.mutable_collect() = plan_identity(old_cfg.collect());
  *h.mutable_sim() = old_cfg.sim();
  ASSERT_FALSE(h.collect().has_play_speed());
  EXPECT_EQ(plan_mismatch(h, load_config("cpu", {"collect.seed=3", "collect.play_speed=1"}).collect(), old_cfg.sim()),
            "");
  const proto::Config fast = load_config("cpu", {"collect.seed=3", "collect.play_speed=1.5"});
  EXPECT_NE(plan_mismatch(h, fast.collect(), fast.sim()).find("play_speed"), std::string::npos);
}

// a scene at rest: the first states the env gives after a reset.
std::vector<float> rest_state() {
  auto scene = sim::Scene::load_default();
  proto::SimConfig sc;
  sim::Env env(scene, sc);
  env.reset(11);
  std::vector<float> s(sim::kStateDim);
  env.state(s.data());
  return s;
}

TEST(Events, DrawerOpenedOnceIsOneEvent) {
  std::vector<float> s0 = rest_state();
  s0[sim::kDrawer] = 0.0f;
  ASSERT_TRUE(sim::task_valid(sim::Task::kOpenDrawer, s0.data()));
  // 20 frames still, 20 frames opening to 0.25, 60 frames open.
  const int T = 100;
  std::vector<float> states;
  for (int t = 0; t < T; ++t) {
    std::vector<float> s = s0;
    s[sim::kDrawer] = t < 20 ? 0.f : t < 40 ? 0.25f * float(t - 20) / 20.f : 0.25f;
    states.insert(states.end(), s.begin(), s.end());
  }
  const auto ev = find_events(states.data(), T, 32);
  int opens = 0;
  for (const auto& e : ev) {
    if (e.task() != "open_drawer") continue;
    ++opens;
    EXPECT_GT(e.frame(), 20);
    EXPECT_LE(e.frame(), 40);
    EXPECT_EQ(e.start_frame(), std::max(0, e.frame() - 32));
    // it is the first frame the oracle calls a success
    EXPECT_TRUE(sim::task_success(sim::Task::kOpenDrawer, &states[size_t(e.start_frame()) * 19],
                                  &states[size_t(e.frame()) * 19]));
    EXPECT_FALSE(sim::task_success(sim::Task::kOpenDrawer, &states[size_t(e.start_frame()) * 19],
                                   &states[size_t(e.frame() - 1) * 19]));
  }
  EXPECT_EQ(opens, 1);
  // a still stream has no events
  std::vector<float> still;
  for (int t = 0; t < T; ++t) still.insert(still.end(), s0.begin(), s0.end());
  EXPECT_TRUE(find_events(still.data(), T, 32).empty());
}

TEST(Events, LightsToggleOnEachPress) {
  std::vector<float> s0 = rest_state();
  std::vector<float> states;
  // red pressed at 10..14, released, pressed again at 30..34; blue held from the start.
  for (int t = 0; t < 50; ++t) {
    std::vector<float> s = s0;
    s[sim::kRed] = (t >= 10 && t < 15) || (t >= 30 && t < 35) ? 0.015f : 0.f;
    s[sim::kBlue] = 0.015f;
    states.insert(states.end(), s.begin(), s.end());
  }
  std::vector<uint32_t> l(50);
  track_lights(states.data(), 50, 0, l.data());
  EXPECT_EQ(l[0], 0u);
  EXPECT_EQ(l[9], 0u);
  EXPECT_EQ(l[10], 1u);  // red on
  EXPECT_EQ(l[29], 1u);
  EXPECT_EQ(l[30], 0u);  // red off again
  EXPECT_EQ(l[49], 0u);  // blue held from the start never toggles
}

}  // namespace
}  // namespace mcil::collect
