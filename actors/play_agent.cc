// the play agent and demonstration episodes (play_agent.h).
#include "actors/play_agent.h"

#include <algorithm>

namespace mcil::actors {

using namespace mcil::sim;

PlayAgent::PlayAgent(uint64_t seed, float speed) : rng_(seed), speed_(speed) {}

namespace {
// how often each valid task is picked, relative to 1: the three buttons are always valid, so they
// share one task's weight between them; tasks that are valid only in rarer scenes (block in the
// drawer, upright, drawer moves) are picked more when they can be.
float task_weight(Task t) {
  switch (t) {
    case Task::kPushRed:
    case Task::kPushGreen:
    case Task::kPushBlue:
      return 0.4f;
    case Task::kGraspLift:
    case Task::kSweep:
    case Task::kKnock:
    case Task::kGraspUpright:
    case Task::kOpenDrawer:
    case Task::kCloseDrawer:
      return 2.5f;
    default:
      return 1.0f;
  }
}
}  // namespace

void PlayAgent::choose(const float* s) {
  ++started_;
  const uint64_t seed = rng_();
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  BlockPlace place = block_place(s);
  // stuck: the block is where no behaviour can use it (tilted, wedged, or in the open drawer but
  // under the desk edge, out of reach).
  bool unusable = place == BlockPlace::kOther ||
                  (place == BlockPlace::kDrawer && s[kDrawer] >= 0.18f && !task_valid(Task::kGraspLift, s));
  stuck_ = unusable ? stuck_ + 1 : 0;
  // a held block (after a grasp) is put somewhere: into the shelf or back on the desk.
  if (place == BlockPlace::kHeld) {
    if (u(rng_) < 0.5f) {
      skill_ = make_skill(Task::kPutInShelf, seed, speed_);
      name_ = task_name(Task::kPutInShelf);
    } else {
      skill_ = make_motion(6, seed, s, speed_);
      name_ = "motion:place";
    }
    return;
  }
  // mostly task skills (weighted over the valid ones); otherwise untargeted motion.
  if (u(rng_) < 0.78f) {
    int n = 0;
    float total = 0;
    for (int i = 0; i < kNumTasks; ++i) {
      if (!task_valid(static_cast<Task>(i), s)) continue;
      valid_[n++] = static_cast<Task>(i);
      total += task_weight(static_cast<Task>(i));
    }
    if (n > 0) {
      float pick = u(rng_) * total;
      Task t = valid_[n - 1];
      for (int k = 0; k < n; ++k) {
        pick -= task_weight(valid_[k]);
        if (pick <= 0) {
          t = valid_[k];
          break;
        }
      }
      skill_ = make_skill(t, seed, speed_);
      name_ = task_name(t);
      return;
    }
  }
  // block helpers keep upright-block tasks in the stream; the rest is free motion.
  int kind;
  if (place == BlockPlace::kFlat && u(rng_) < 0.35f) {
    kind = 7;  // stand_up
  } else {
    static const int kFree[] = {0, 1, 2, 3, 4, 5};
    kind = kFree[std::uniform_int_distribution<int>(0, 5)(rng_)];
  }
  skill_ = make_motion(kind, seed, s, speed_);
  name_ = std::string("motion:") + motion_name(kind);
}

void PlayAgent::act(const float* s, float* a) {
  // a behaviour runs to its end; at most 400 steps, so nothing can stall the stream.
  for (int tries = 0; tries < 4; ++tries) {
    if (!skill_) {
      choose(s);
      steps_in_ = 0;
    }
    if (skill_->act(s, a) && ++steps_in_ < 400) return;
    skill_.reset();
  }
  std::copy(s, s + kProprioDim, a);  // nothing wanted to move: hold still this step
}

bool run_demo(Env& env, Task task, uint64_t seed, std::vector<float>& states, std::vector<float>& actions, float speed,
              const std::function<void(float*)>& perturb) {
  constexpr int max_steps = 300;
  Rng rng(seed);
  float start[kStateDim], s[kStateDim], a[kActionDim];
  sample_valid_start(task, rng, start);
  env.reset_to(start);
  env.state(start);
  auto skill = make_skill(task, rng(), speed);
  states.clear();
  actions.clear();
  bool success = false;
  for (int t = 0; t < max_steps; ++t) {
    env.state(s);
    if (!skill->act(s, a)) break;
    states.insert(states.end(), s, s + kStateDim);
    actions.insert(actions.end(), a, a + kActionDim);
    if (perturb) perturb(a);
    env.step(a);
    env.state(s);
    success = success || task_success(task, start, s);
  }
  return success;
}

}  // namespace mcil::actors
