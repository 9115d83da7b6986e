// scripted play and demonstrations (docs/design.md §3).
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "actors/skills.h"
#include "sim/env.h"
#include "sim/tasks.h"

namespace mcil::actors {

// one long unsegmented stream of feasible behaviours: picks a task skill valid from the state
// (or an untargeted motion), runs it to its end, picks the next. no env access: it only acts.
class PlayAgent {
 public:
  // speed: the skills' tempo (make_skill; collect.play_speed).
  explicit PlayAgent(uint64_t seed, float speed = 1.0f);
  void act(const float* state19, float* action8);
  std::string_view current_behaviour() const { return name_; }  // task name or "motion:<kind>"
  int64_t behaviours_started() const { return started_; }
  // true once the block has sat where no behaviour can use it (tilted, wedged) for a few choices:
  // the collector should reset the scene then (as it should when sim::scene_lost() holds).
  bool wants_reset() const { return stuck_ >= 3; }
  // call after the environment was reset under the agent: drops the running behaviour.
  void reset() {
    skill_.reset();
    stuck_ = 0;
    name_ = "none";
  }

 private:
  void choose(const float* state19);
  std::mt19937_64 rng_;
  float speed_;
  std::unique_ptr<Skill> skill_;
  std::string name_ = "none";
  int64_t started_ = 0;
  int stuck_ = 0, steps_in_ = 0;
  sim::Task valid_[sim::kNumTasks];
};

// demonstrations: an isolated episode of `task` from a valid start (env reset inside, start drawn
// from `seed`); runs the scripted skill at `speed` (make_skill) until it finishes, at most 300
// control steps (the slowest skill at the lowest speed takes about 250).
// states: T*19 (the state before each action), actions: T*8. returns whether the oracle saw success.
// `perturb` (may be empty) changes each action after it is recorded and before it is executed
// (collect.noise_*: the skill's clean command is recorded, a perturbed one runs).
bool run_demo(sim::Env& env, sim::Task task, uint64_t seed, std::vector<float>& states, std::vector<float>& actions,
              float speed = 1.0f, const std::function<void(float*)>& perturb = {});

}  // namespace mcil::actors
