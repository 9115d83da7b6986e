// the annotator on physics: scripted demonstrations of every task (actors/, MuJoCo) are
// annotated whole, and their last 32 frames as a play-sized window. prints the precision.
//
// the reference is independent of lang::find_events: events are tracked live, one Env state at a
// time as the episode plays, the way eval::run_episode (evaluator/episode.cc) scores a rollout:
// a start state is kept and sim::task_valid / sim::task_success (sim/tasks.h) are asked at every
// later step. not eval::EventTracker: it starts each check 32 frames back and waits 32 frames
// before a task fires again, which is not a window's start, and it lives in mcil_evaluator,
// which builds on mcil_lang.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <cstdio>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "actors/play_agent.h"
#include "lang/annotator.h"
#include "proto/config.h"

namespace mcil::lang {
namespace {

// live events of every window of up to kSpan frames: each pushed state is a window start, and
// each later state (up to kSpan - 1 frames on, within the same episode) is checked against it.
class LiveEvents {
 public:
  static constexpr int kSpan = 32;  // the longest window, in frames
  // the Env's state at the next frame; `reset`: the scene was reset before it (earlier starts end).
  void push(const float* s, bool reset) {
    const int t = frames();
    if (reset) episode_begin_ = t;
    for (int j = 1; j < kSpan && t - j >= episode_begin_; ++j) {
      const float* s0 = start_[(t - j) % kSpan];
      std::array<uint32_t, sim::kNumTasks>& d = done_[t - j];
      for (int k = 0; k < sim::kNumTasks; ++k)
        if ((d[k] & 1u) && sim::task_success(static_cast<sim::Task>(k), s0, s)) d[k] |= 1u << j;
    }
    std::copy(s, s + sim::kStateDim, start_[t % kSpan]);
    std::array<uint32_t, sim::kNumTasks>& d = done_.emplace_back();
    for (int k = 0; k < sim::kNumTasks; ++k) d[k] = sim::task_valid(static_cast<sim::Task>(k), s) ? 1u : 0u;
  }
  int frames() const { return static_cast<int>(done_.size()); }
  // the window [b, b+T), 2 <= T <= kSpan, as the annotator reads it: the first frame f with
  // b < f <= b+T-1 at which `task`, valid at frame b, succeeded from it; -1 if none.
  int first(int b, int T, sim::Task task) const {
    const uint32_t m = done_.at(b)[static_cast<int>(task)] & offsets(T);
    return m ? b + std::countr_zero(m) : -1;
  }
  // success(s_b, s_{b+T-1}): the window's last frame shows the task done.
  bool holds_at_end(int b, int T, sim::Task task) const {
    return (done_.at(b)[static_cast<int>(task)] >> (T - 1)) & 1u;
  }

 private:
  static uint32_t offsets(int T) { return (T >= kSpan ? ~0u : (1u << T) - 1u) & ~1u; }  // bits 1..T-1
  // [start frame][task]: bit 0 task_valid(s_b); bit j task_success(s_b, s_{b+j}).
  std::vector<std::array<uint32_t, sim::kNumTasks>> done_;
  float start_[kSpan][sim::kStateDim];  // the last kSpan states, by frame % kSpan
  int episode_begin_ = 0;
};

// a whole rollout from its first state, as eval::run_episode scores a stage: the first frame each
// task valid there succeeded (-1: never), and whether it holds at the latest frame.
struct FromStart {
  float start[sim::kStateDim];
  int frames = 0;
  bool valid[sim::kNumTasks] = {}, holds[sim::kNumTasks] = {};
  int first[sim::kNumTasks];
  void push(const float* s) {
    for (int k = 0; k < sim::kNumTasks; ++k) {
      const auto task = static_cast<sim::Task>(k);
      if (frames == 0) {
        valid[k] = sim::task_valid(task, s);
        first[k] = -1;
      } else {
        holds[k] = valid[k] && sim::task_success(task, start, s);
        if (holds[k] && first[k] < 0) first[k] = frames;
      }
    }
    if (frames == 0) std::copy(s, s + sim::kStateDim, start);
    ++frames;
  }
};

// does the annotation agree with the events seen live in its window? first(task): the frame of
// the task's event in the window or -1; holds(task): it holds at the window's end. every task a
// clause names is an event; a non-task label means there was none; and when some event holds at
// the end, the main label is one that does (the goal frame shows it).
template <class First, class Holds>
bool agrees_live(const Annotation& a, const First& first, const Holds& holds) {
  bool any = false, any_holds = false;
  for (int k = 0; k < sim::kNumTasks; ++k) {
    any = any || first(static_cast<sim::Task>(k)) >= 0;
    any_holds = any_holds || holds(static_cast<sim::Task>(k));
  }
  const std::optional<sim::Task> main_task = sim::task_from_name(a.label);
  if (!main_task) return !any && is_non_task_label(a.label);
  if (first(*main_task) < 0) return false;
  for (const std::string& l : a.described)
    if (const auto t = sim::task_from_name(l); t && first(*t) < 0) return false;
  return !any_holds || holds(*main_task);
}

// catches (worked out, not run): the annotator's main pick taking the first event instead of the
// latest one that holds at the end (a demo whose skill causes another event first is named after
// that one); label_agrees passed it, since the first event is an event too.
TEST(AnnotatorOnDemos, EveryTaskDemoIsAnnotatedAsItsTask) {
  const proto::Config cfg = load_config("cpu");
  proto::SimConfig sc = cfg.sim();
  sc.set_pixels(false);
  sim::Env env(sim::Scene::load(sc), sc);
  std::vector<float> states, actions;
  int demos = 0, right = 0, agree = 0, live_agree = 0, windows = 0, window_agree = 0, window_live = 0;
  constexpr int kPerTask = 6;
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto task = static_cast<sim::Task>(t);
    int ok_here = 0;
    for (int i = 0; i < kPerTask; ++i) {
      LiveEvents live;
      FromStart whole;
      float s[sim::kStateDim];
      // run_demo calls this before each step, once it has recorded the state: the Env holds that
      // state now. the action is left alone, so the demo is the one run_demo plays without it.
      const auto watch = [&](float*) {
        env.state(s);
        live.push(s, false);
        whole.push(s);
      };
      if (!actors::run_demo(env, task, 7000 + 100 * t + i, states, actions, 1.0f, watch)) continue;  // skill failed
      const int T = static_cast<int>(states.size() / sim::kStateDim);
      if (T < 2) continue;
      ASSERT_EQ(live.frames(), T) << "the live stream is not the recorded demo";
      ++ok_here;
      ++demos;
      const Annotation a = annotate(states.data(), T, i);
      right += a.label == sim::task_name(task);
      agree += label_agrees(a, states.data(), T);
      const bool whole_live = agrees_live(
          a, [&](sim::Task k) { return whole.first[static_cast<int>(k)]; },
          [&](sim::Task k) { return whole.holds[static_cast<int>(k)]; });
      live_agree += whole_live;
      if (a.label != sim::task_name(task) || !whole_live)
        std::printf("demo of %s annotated %s (live agreement %d): %s\n", std::string(sim::task_name(task)).c_str(),
                    a.label.c_str(), whole_live, a.text.c_str());
      const int w = std::min(T, LiveEvents::kSpan);
      const float* last = states.data() + static_cast<size_t>(T - w) * sim::kStateDim;
      const Annotation b = annotate(last, w, i);
      ++windows;
      window_agree += label_agrees(b, last, w);
      window_live += agrees_live(
          b, [&](sim::Task k) { return live.first(T - w, w, k); },
          [&](sim::Task k) { return live.holds_at_end(T - w, w, k); });
    }
    EXPECT_GT(ok_here, 0) << "no successful demo of " << sim::task_name(task) << " to annotate";
  }
  std::printf(
      "demos %d: annotated as their task %d (%.1f%%), live-event agreement %d (%.1f%%), oracle agreement %d "
      "(%.1f%%); last-32 windows %d, live-event agreement %d (%.1f%%), oracle agreement %d (%.1f%%)\n",
      demos, right, 100.0 * right / demos, live_agree, 100.0 * live_agree / demos, agree, 100.0 * agree / demos,
      windows, window_live, 100.0 * window_live / windows, window_agree, 100.0 * window_agree / windows);
  // lang/README.md and BENCHMARKS.md: 108/108 annotated as their task, oracle agreement 100% (both).
  EXPECT_EQ(demos, sim::kNumTasks * kPerTask);
  EXPECT_EQ(right, demos);  // the scripted task: a reference the annotator never sees
  EXPECT_EQ(live_agree, demos);
  EXPECT_EQ(window_live, windows);
  // label_agrees recomputes the annotator's own events: it checks only the motion clauses here.
  EXPECT_EQ(agree, demos);
  EXPECT_EQ(window_agree, windows);
}

// play: the scripted play agent's unsegmented stream (5 minutes at 30 Hz), random windows of
// 16..32 steps as replay/ draws them. every label must agree with the events tracked live while
// the stream played; task labels are also compared with the skill the agent was running
// (reported, loosely checked).
// catches (worked out, not run): find_events's loop stopping at k < T - 1, so an event at a
// window's last frame is dropped and the window reads as a motion; label_agrees, recomputing the
// same find_events, passed it.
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
  LiveEvents live;                   // fed as the stream plays, before any window is drawn
  int ep = 0;
  float action[sim::kActionDim];
  for (int t = 0; t < kSteps; ++t) {
    float* s = states.data() + static_cast<size_t>(t) * sim::kStateDim;
    env.state(s);
    bool reset = false;
    if (agent.wants_reset() || sim::scene_lost(s)) {
      env.reset(1000 + t);
      agent.reset();
      env.state(s);
      ++ep;
      reset = true;
    }
    live.push(s, reset);
    agent.act(s, action);
    running[t] = std::string(agent.current_behaviour());
    episode[t] = ep;
    env.step(action);
  }
  std::mt19937_64 rng(5);
  int windows = 0, agree = 0, live_agree = 0, task_labels = 0, agent_agree = 0;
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
    const bool ok = agrees_live(
        a, [&](sim::Task k) { return live.first(b, T, k); }, [&](sim::Task k) { return live.holds_at_end(b, T, k); });
    live_agree += ok;
    if (!ok)
      std::printf("window [%d,%d) says %s, against the live events: %s\n", b, b + T, a.label.c_str(), a.text.c_str());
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
      "play windows %d: live-event agreement %d (%.2f%%), oracle agreement %d (%.2f%%); task labels %d, of which "
      "the agent was running that skill %d (%.1f%%)\n",
      windows, live_agree, 100.0 * live_agree / windows, agree, 100.0 * agree / windows, task_labels, agent_agree,
      task_labels ? 100.0 * agent_agree / task_labels : 0.0);
  for (auto& [l, n] : hist) std::printf("  %-24s %5d\n", l.c_str(), n);
  // README: "100% oracle agreement on real play windows".
  EXPECT_EQ(live_agree, windows);
  // label_agrees recomputes the annotator's own events: it checks only the motion clauses here.
  EXPECT_EQ(agree, windows);
  EXPECT_GT(hist.size(), 8u);  // play shows many kinds of behaviour
  // the agent's intent is not the oracle's reading: lifting the block to stand it up is a
  // grasp_flat, a sweep towards the drawer passes 10 cm to the right first (sweep_right), a
  // "partial" door move can close the door. those windows are labelled by what happened, so
  // this share stays below 100% by design (84.7% on this stream); it guards against gross errors.
  if (task_labels > 0) {
    EXPECT_GE(static_cast<double>(agent_agree) / task_labels, 0.7);
  }
}

}  // namespace
}  // namespace mcil::lang
