// the annotator on physics: scripted demonstrations of every task (actors/, MuJoCo) are
// annotated whole, and their last 32 frames as a play-sized window. prints the precision.
#include <gtest/gtest.h>

#include <cstdio>
#include <map>
#include <random>

#include "actors/play_agent.h"
#include "lang/annotator.h"
#include "proto/config.h"

namespace mcil::lang {
namespace {

TEST(AnnotatorOnDemos, EveryTaskDemoIsAnnotatedAsItsTask) {
  const proto::Config cfg = load_config("cpu");
  proto::SimConfig sc = cfg.sim();
  sc.set_pixels(false);
  sim::Env env(sim::Scene::load(sc), sc);
  std::vector<float> states, actions;
  int demos = 0, right = 0, agree = 0, windows = 0, window_agree = 0;
  constexpr int kPerTask = 6;
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto task = static_cast<sim::Task>(t);
    int ok_here = 0;
    for (int i = 0; i < kPerTask; ++i) {
      if (!actors::run_demo(env, task, 7000 + 100 * t + i, states, actions)) continue;  // skill failed
      const int T = static_cast<int>(states.size() / sim::kStateDim);
      if (T < 2) continue;
      ++ok_here;
      ++demos;
      const Annotation a = annotate(states.data(), T, i);
      right += a.label == sim::task_name(task);
      agree += label_agrees(a, states.data(), T);
      if (a.label != sim::task_name(task))
        std::printf("demo of %s annotated %s: %s\n", std::string(sim::task_name(task)).c_str(), a.label.c_str(),
                    a.text.c_str());
      const int w = std::min(T, 32);
      const float* last = states.data() + static_cast<size_t>(T - w) * sim::kStateDim;
      const Annotation b = annotate(last, w, i);
      ++windows;
      window_agree += label_agrees(b, last, w);
    }
    EXPECT_GT(ok_here, 0) << "no successful demo of " << sim::task_name(task) << " to annotate";
  }
  std::printf(
      "demos %d: annotated as their task %d (%.1f%%), oracle agreement %d (%.1f%%); last-32 windows %d, "
      "oracle agreement %d (%.1f%%)\n",
      demos, right, 100.0 * right / demos, agree, 100.0 * agree / demos, windows, window_agree,
      100.0 * window_agree / windows);
  EXPECT_GE(static_cast<double>(right) / demos, 0.95);
  EXPECT_EQ(agree, demos);
  EXPECT_EQ(window_agree, windows);
}

// play: the scripted play agent's unsegmented stream (5 minutes at 30 Hz), random windows of
// 16..32 steps as replay/ draws them. every label must agree with the oracle events; task labels
// are also compared with the skill the agent was running (reported, loosely checked).
TEST(AnnotatorOnPlay, WindowsAgreeWithOraclesAndWithTheAgent) {
  const proto::Config cfg = load_config("cpu");
  proto::SimConfig sc = cfg.sim();
  sc.set_pixels(false);
  sim::Env env(sim::Scene::load(sc), sc);
  env.reset(11);
  actors::PlayAgent agent(11);
  constexpr int kSteps = 9000;
  std::vector<float> states(static_cast<size_t>(kSteps) * sim::kStateDim);
  std::vector<std::string> running(kSteps);
  std::vector<int> episode(kSteps);  // windows never cross a reset
  int ep = 0;
  float action[sim::kActionDim];
  for (int t = 0; t < kSteps; ++t) {
    float* s = states.data() + static_cast<size_t>(t) * sim::kStateDim;
    env.state(s);
    if (agent.wants_reset() || sim::scene_lost(s)) {
      env.reset(1000 + t);
      agent.reset();
      env.state(s);
      ++ep;
    }
    agent.act(s, action);
    running[t] = std::string(agent.current_behaviour());
    episode[t] = ep;
    env.step(action);
  }
  std::mt19937_64 rng(5);
  int windows = 0, agree = 0, task_labels = 0, agent_agree = 0;
  std::map<std::string, int> hist;
  while (windows < 3000) {
    const int T = 16 + static_cast<int>(rng() % 17);
    const int b = static_cast<int>(rng() % (kSteps - T));
    if (episode[b] != episode[b + T - 1]) continue;
    const float* w = states.data() + static_cast<size_t>(b) * sim::kStateDim;
    const Annotation a = annotate(w, T, rng());
    ++windows;
    ++hist[a.label];
    agree += label_agrees(a, w, T);
    if (sim::task_from_name(a.label)) {
      ++task_labels;
      bool ran = false;
      for (int t = b; t < b + T; ++t) ran |= running[t] == a.label;
      agent_agree += ran;
      if (!ran)
        std::printf("window [%d,%d) says %s, agent ran %s..%s: %s\n", b, b + T, a.label.c_str(), running[b].c_str(),
                    running[b + T - 1].c_str(), a.text.c_str());
    }
  }
  std::printf(
      "play windows %d: oracle agreement %d (%.2f%%); task labels %d, of which the agent was running that "
      "skill %d (%.1f%%)\n",
      windows, agree, 100.0 * agree / windows, task_labels, agent_agree,
      task_labels ? 100.0 * agent_agree / task_labels : 0.0);
  for (auto& [l, n] : hist) std::printf("  %-24s %5d\n", l.c_str(), n);
  EXPECT_GE(static_cast<double>(agree) / windows, 0.99);
  EXPECT_GT(hist.size(), 8u);  // play shows many kinds of behaviour
  // the agent's intent is not the oracle's reading: lifting the block to stand it up is a
  // grasp_flat, a sweep towards the drawer passes 10 cm to the right first (sweep_right), a
  // "partial" door move can close the door. those windows are labelled by what happened, so
  // this share stays below 100% by design (84.7% on this stream); it guards against gross errors.
  if (task_labels > 0) EXPECT_GE(static_cast<double>(agent_agree) / task_labels, 0.7);
}

}  // namespace
}  // namespace mcil::lang
