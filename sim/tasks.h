// the 18 tasks of the paper as oracles on the 19-float state (env.h), their validity tests,
// samplers of valid start states, and the valid Chain-N sequences. thresholds are in tasks.cc,
// documented beside each test, and in sim/README.md.
#pragma once
#include <array>
#include <cstdint>
#include <optional>
#include <random>
#include <string_view>
#include <vector>

#include "sim/env.h"

namespace mcil::sim {

enum class Task : int {
  kOpenSliding,
  kCloseSliding,
  kOpenDrawer,
  kCloseDrawer,
  kGraspFlat,
  kGraspLift,
  kGraspUpright,
  kKnock,
  kPullOutShelf,
  kPutInShelf,
  kPushRed,
  kPushGreen,
  kPushBlue,
  kRotateLeft,
  kRotateRight,
  kSweep,
  kSweepLeft,
  kSweepRight
};
inline constexpr int kNumTasks = 18;

std::string_view task_name(Task);  // "open_sliding", ... as in docs/design.md §2
std::optional<Task> task_from_name(std::string_view);

// can `task` be done from this state (the state at the start of the attempt)?
bool task_valid(Task, const float* start19);
// has `task` been done, comparing the attempt's start state with the state now?
bool task_success(Task, const float* start19, const float* now19);

// where the block is, as the oracles see it.
enum class BlockPlace : int { kFlat, kUpright, kShelf, kDrawer, kHeld, kOther };
BlockPlace block_place(const float* s19);
std::string_view block_place_name(BlockPlace);
// true when the scene can no longer be played (block fell off the desk, into the bin, ...):
// a play collector should start a new episode (reset) when this holds.
bool scene_lost(const float* s19);

// the symbolic scene the chain rules work on: door and drawer open or closed, where the block is.
struct Symbolic {
  bool door_open = false, drawer_open = false;
  BlockPlace block = BlockPlace::kFlat;
  bool operator==(const Symbolic&) const = default;
};
Symbolic symbolic(const float* s19);
bool symbolic_valid(Task, const Symbolic&);
Symbolic symbolic_effect(Task, const Symbolic&);  // the scene after a successful `task`

// samplers: a scene state (19 floats, gripper at neutral) drawn from `rng`.
using Rng = std::mt19937_64;
void sample_scene(Rng& rng, const Symbolic& sym, float* out19);  // realize a symbolic scene
void sample_any_start(Rng& rng, float* out19);                   // any playable scene (play resets)
void sample_valid_start(Task, Rng& rng, float* out19);           // task_valid() holds on the result
// a start from which the whole chain is valid stage after stage (by the symbolic rules).
void sample_chain_start(const std::vector<Task>& chain, Rng& rng, float* out19);

// every Chain-N: sequences of N distinct tasks where each task is valid in the (symbolic) scene
// the previous ones leave, from some start scene. sorted lexicographically by task id.
std::vector<std::vector<Task>> enumerate_chains(int n);

}  // namespace mcil::sim
