// scripted skills: one per task, solving it from any valid start with randomized waypoints,
// speeds, approaches and grasps. a skill reads the state and writes the next absolute action.
#pragma once
#include <cstdint>
#include <memory>

#include "sim/env.h"
#include "sim/tasks.h"

namespace mcil::actors {

class Skill {
 public:
  virtual ~Skill() = default;
  // writes the next action (8 floats); returns false when finished (action8 is then a hold).
  virtual bool act(const float* state19, float* action8) = 0;
};

// speed multiplies every rate of the motion (position, angles, fingers; not the holds):
// collect.play_speed, 1 = the tempo the skills were written at; in [kMinSpeed, kMaxSpeed], else
// std::invalid_argument.
inline constexpr float kMinSpeed = 0.75f, kMaxSpeed = 2.0f;
std::unique_ptr<Skill> make_skill(sim::Task, uint64_t seed, float speed = 1.0f);

// untargeted motions for play (reach somewhere, hover, partial door/drawer moves, gripper
// fiddling, pause, and two block helpers: place a held block, stand a flat block upright);
// `kind` in [0, kNumMotions), see motion_name().
inline constexpr int kNumMotions = 8;
std::unique_ptr<Skill> make_motion(int kind, uint64_t seed, const float* state19, float speed = 1.0f);
const char* motion_name(int kind);

}  // namespace mcil::actors
