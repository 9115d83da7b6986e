// the play agent: one long stream in which every task family appears, succeeding, many times.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <string>

#include "actors/play_agent.h"

namespace mcil::actors {
namespace {

TEST(PlayAgent, LongStreamCoversEveryTask) {
  proto::SimConfig cfg;
  sim::Env env(sim::Scene::load(cfg), cfg);
  env.reset(7);
  PlayAgent agent(11);
  float s[sim::kStateDim], a[sim::kActionDim], start[sim::kStateDim];
  std::map<std::string, int> started, solved;
  std::string cur;
  bool done = false;
  int resets = 0;
  const int kSteps = 30000;  // ~17 simulated minutes
  for (int t = 0; t < kSteps; ++t) {
    env.state(s);
    if (sim::scene_lost(s) || agent.wants_reset()) {
      ++resets;
      env.reset(1000 + t);
      agent.reset();
      env.state(s);
    }
    agent.act(s, a);
    if (agent.current_behaviour() != cur) {
      cur = agent.current_behaviour();
      ++started[cur];
      std::copy(s, s + sim::kStateDim, start);
      done = false;
    }
    env.step(a);
    env.state(s);
    auto task = sim::task_from_name(cur);
    if (task && !done && sim::task_success(*task, start, s)) {
      done = true;
      ++solved[cur];
    }
  }
  for (int i = 0; i < sim::kNumTasks; ++i) {
    std::string name(sim::task_name(static_cast<sim::Task>(i)));
    EXPECT_GE(solved[name], 2) << name << " started " << started[name] << " times";
  }
  int motions = 0;
  for (auto& [k, v] : started)
    if (k.rfind("motion:", 0) == 0) motions += v;
  EXPECT_GE(motions, 20);
  EXPECT_LE(resets, 10);
  EXPECT_GE(agent.behaviours_started(), 200);
}

// collect.play_speed reaches every behaviour the agent starts: at speed 2 the same number of
// frames holds many more behaviours, and no single one runs longer than at speed 1.
TEST(PlayAgent, FasterTempoFitsMoreBehavioursInTheSameFrames) {
  proto::SimConfig cfg;
  auto scene = sim::Scene::load(cfg);
  auto run = [&](float speed, int* longest) {
    sim::Env env(scene, cfg);
    env.reset(7);
    PlayAgent agent(11, speed);
    float s[sim::kStateDim], a[sim::kActionDim];
    std::string cur;
    int len = 0;
    *longest = 0;
    for (int t = 0; t < 6000; ++t) {
      env.state(s);
      if (sim::scene_lost(s) || agent.wants_reset()) {
        env.reset(1000 + t);
        agent.reset();
        env.state(s);
      }
      agent.act(s, a);
      len = agent.current_behaviour() == cur ? len + 1 : 1;
      cur = agent.current_behaviour();
      *longest = std::max(*longest, len);
      env.step(a);
    }
    return agent.behaviours_started();
  };
  int longest_1 = 0, longest_2 = 0;
  const int64_t at_1 = run(1.0f, &longest_1), at_2 = run(2.0f, &longest_2);
  EXPECT_GT(at_2, at_1 * 13 / 10) << "speed 1: " << at_1 << " behaviours, speed 2: " << at_2;
  EXPECT_LT(longest_2, longest_1) << "the longest behaviour at speed 2 should be shorter";
}

TEST(PlayAgent, SameSeedSameStream) {
  proto::SimConfig cfg;
  auto scene = sim::Scene::load(cfg);
  std::vector<float> out[2];
  for (int r = 0; r < 2; ++r) {
    sim::Env env(scene, cfg);
    env.reset(3);
    PlayAgent agent(4);
    float s[sim::kStateDim], a[sim::kActionDim];
    for (int t = 0; t < 1500; ++t) {
      env.state(s);
      agent.act(s, a);
      env.step(a);
      out[r].insert(out[r].end(), a, a + sim::kActionDim);
    }
  }
  EXPECT_EQ(out[0], out[1]);
}

}  // namespace
}  // namespace mcil::actors
