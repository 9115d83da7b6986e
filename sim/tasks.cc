// the 18 task oracles, their validity tests, start samplers and the Chain-N enumeration.
// every threshold is a named constant below with the reason for its value; sim/README.md
// repeats them in one table. the scene's geometry is in scene_facts.h.
#include "sim/tasks.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <stdexcept>
#include <string>

#include "sim/geometry.h"
#include "sim/scene_facts.h"

namespace mcil::sim {

namespace {

constexpr const char* kNames[kNumTasks] = {
    "open_sliding",  "close_sliding", "open_drawer",    "close_drawer", "grasp_flat", "grasp_lift",
    "grasp_upright", "knock",         "pull_out_shelf", "put_in_shelf", "push_red",   "push_green",
    "push_blue",     "rotate_left",   "rotate_right",   "sweep",        "sweep_left", "sweep_right"};

// --- thresholds ---
// door and drawer: "open" / "closed" must be clearly apart (the door travels 0.20, the drawer
// 0.25), and a task is valid only from clearly the other side, so success always means a real
// move of at least 7 cm.
constexpr float kDoorOpen = 0.15f, kDoorClosed = 0.05f, kDoorValidOpen = 0.08f, kDoorValidClose = 0.12f;
constexpr float kDrawerOpen = 0.18f, kDrawerClosed = 0.05f, kDrawerValidOpen = 0.08f, kDrawerValidClose = 0.12f;
// symbolic open/closed split for the chain rules (halfway).
constexpr float kDoorSymOpen = 0.10f, kDrawerSymOpen = 0.10f;
// buttons travel 0.015: pressed past 2/3 of it (same as the light, env.h); not pressed below 0.004.
constexpr float kButtonPressed = kButtonLightOn, kButtonReleased = 0.004f;
// the block's long axis counts as vertical when |z component| > 0.85 (within ~32 deg), horizontal
// when < 0.35 (within ~20 deg).
constexpr float kUprightAxis = 0.85f, kFlatAxis = 0.35f;
// resting heights: flat 0.025, upright 0.05; allow 1.5 cm either way (soft contacts, tilt).
constexpr float kRestTol = 0.015f;
// grasps: lifted 5 cm above where it started and still within 6 cm of the grasp point.
constexpr float kLift = 0.05f, kHeldDist = 0.06f;
// rotations: the long axis turned at least 0.6 rad (34 deg, mod pi since the block is symmetric)
// and the block still flat, within 10 cm of where it was.
constexpr float kRotate = 0.6f, kRotateStay = 0.10f;
// sweeps: moved at least 10 cm sideways, still flat or upright on the desk.
constexpr float kSweep = 0.10f;
// grasp_lift reaches into the drawer only where it is out from under the desk (front edge
// y = -0.25, with room for the fingers).
constexpr float kDrawerReachY = -0.29f;

float axis_z(const float* s) { return -std::sin(s[kBlockEuler + 1]); }  // long axis, z component
float block_yaw(const float* s) { return s[kBlockEuler + 2]; }

bool over_desk(float x, float y) {
  bool in_cab = x > kCabXLo && x < kCabXHi && y > kCabYLo && y < kCabYHi;
  return std::abs(x) < kDeskUsableX && y > kDeskYLo && y < kDeskYHi && !in_cab;
}

bool in_drawer(const float* s) {
  float x = s[kBlockPos], y = s[kBlockPos + 1], z = s[kBlockPos + 2], r = s[kDrawer];
  return x > kDrawerXLo && x < kDrawerXHi && y > kDrawerYLo0 - r && y < kDrawerYHi0 - r && z > kDrawerFloorZ - 0.005f &&
         z < -0.06f;
}

bool in_shelf(const float* s) {
  float x = s[kBlockPos], y = s[kBlockPos + 1], z = s[kBlockPos + 2];
  return x > kCabXLo && x < kCabXHi && y > kCabYLo && y < kCabYHi && z > kShelfTopZ + 0.005f && z < kShelfTopZ + 0.08f;
}

bool resting_on_desk(const float* s) {
  BlockPlace p = block_place(s);
  return p == BlockPlace::kFlat || p == BlockPlace::kUpright;
}

}  // namespace

std::string_view task_name(Task t) {
  int i = static_cast<int>(t);
  if (i < 0 || i >= kNumTasks) return "unknown";
  return kNames[i];
}

std::optional<Task> task_from_name(std::string_view name) {
  for (int i = 0; i < kNumTasks; ++i)
    if (name == kNames[i]) return static_cast<Task>(i);
  return std::nullopt;
}

BlockPlace block_place(const float* s) {
  float x = s[kBlockPos], y = s[kBlockPos + 1], z = s[kBlockPos + 2];
  float az = std::abs(axis_z(s));
  if (in_drawer(s)) return BlockPlace::kDrawer;
  if (in_shelf(s)) return BlockPlace::kShelf;
  if (over_desk(x, y)) {
    if (az < kFlatAxis && std::abs(z - kBlockHalfShort) < kRestTol) return BlockPlace::kFlat;
    if (az > kUprightAxis && std::abs(z - kBlockHalfLong) < kRestTol) return BlockPlace::kUpright;
    if (z > kBlockHalfShort + 0.02f && dist3(s + kGripperPos, s + kBlockPos) < kHeldDist) return BlockPlace::kHeld;
  }
  return BlockPlace::kOther;
}

std::string_view block_place_name(BlockPlace p) {
  switch (p) {
    case BlockPlace::kFlat:
      return "flat";
    case BlockPlace::kUpright:
      return "upright";
    case BlockPlace::kShelf:
      return "shelf";
    case BlockPlace::kDrawer:
      return "drawer";
    case BlockPlace::kHeld:
      return "held";
    default:
      return "other";
  }
}

bool scene_lost(const float* s) {
  // below the drawer floor (on the room floor or in the bin) or outside the desk's reach; a
  // block in mid-fall into the drawer is not lost.
  float x = s[kBlockPos], y = s[kBlockPos + 1], z = s[kBlockPos + 2];
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) return true;
  return z < kDrawerFloorZ - 0.03f || std::abs(x) > 0.6f || y < -0.62f || y > 0.42f;
}

bool task_valid(Task t, const float* s) {
  BlockPlace p = block_place(s);
  float bx = s[kBlockPos], by = s[kBlockPos + 1];
  switch (t) {
    case Task::kOpenSliding:
      return s[kDoor] <= kDoorValidOpen;
    case Task::kCloseSliding:
      return s[kDoor] >= kDoorValidClose;
    case Task::kOpenDrawer:
      return s[kDrawer] <= kDrawerValidOpen;
    case Task::kCloseDrawer:
      return s[kDrawer] >= kDrawerValidClose;
    case Task::kGraspFlat:
      return p == BlockPlace::kFlat;
    case Task::kGraspUpright:
      return p == BlockPlace::kUpright;
    case Task::kGraspLift:
      return p == BlockPlace::kDrawer && s[kDrawer] >= kDrawerOpen && by <= kDrawerReachY;
    case Task::kKnock:
      return p == BlockPlace::kUpright;
    case Task::kPullOutShelf:
      return p == BlockPlace::kShelf;
    case Task::kPutInShelf:
      return p == BlockPlace::kFlat || p == BlockPlace::kHeld;
    case Task::kPushRed:
      return s[kRed] < kButtonReleased;
    case Task::kPushGreen:
      return s[kGreen] < kButtonReleased;
    case Task::kPushBlue:
      return s[kBlue] < kButtonReleased;
    case Task::kRotateLeft:
    case Task::kRotateRight:
      return p == BlockPlace::kFlat;
    // sweep into the drawer: the block flat in front of the buttons/cabinet row, drawer open.
    case Task::kSweep:
      return p == BlockPlace::kFlat && s[kDrawer] >= kDrawerOpen && by <= 0.12f;
    // sideways sweeps need 10 cm of free desk on that side, in front of the cabinet and buttons.
    case Task::kSweepLeft:
      return p == BlockPlace::kFlat && bx >= -0.30f && by <= 0.10f;
    case Task::kSweepRight:
      return p == BlockPlace::kFlat && bx <= 0.40f && by <= 0.14f;
  }
  return false;
}

bool task_success(Task t, const float* s0, const float* s) {
  BlockPlace p = block_place(s);
  switch (t) {
    case Task::kOpenSliding:
      return s[kDoor] >= kDoorOpen;
    case Task::kCloseSliding:
      return s[kDoor] <= kDoorClosed;
    case Task::kOpenDrawer:
      return s[kDrawer] >= kDrawerOpen;
    case Task::kCloseDrawer:
      return s[kDrawer] <= kDrawerClosed;
    case Task::kGraspFlat:
    case Task::kGraspUpright:
      return s[kBlockPos + 2] >= s0[kBlockPos + 2] + kLift && dist3(s + kGripperPos, s + kBlockPos) < kHeldDist;
    case Task::kGraspLift:
    case Task::kKnock:
    case Task::kPullOutShelf:
      if (t == Task::kKnock) return p == BlockPlace::kFlat;
      return resting_on_desk(s);
    case Task::kPutInShelf:
      return p == BlockPlace::kShelf;
    case Task::kPushRed:
      return s[kRed] >= kButtonPressed;
    case Task::kPushGreen:
      return s[kGreen] >= kButtonPressed;
    case Task::kPushBlue:
      return s[kBlue] >= kButtonPressed;
    case Task::kRotateLeft:
    case Task::kRotateRight: {
      if (p != BlockPlace::kFlat) return false;
      float dx = s[kBlockPos] - s0[kBlockPos], dy = s[kBlockPos + 1] - s0[kBlockPos + 1];
      if (dx * dx + dy * dy > kRotateStay * kRotateStay) return false;
      float d = wrap_half(block_yaw(s) - block_yaw(s0));
      return t == Task::kRotateLeft ? d >= kRotate : d <= -kRotate;
    }
    case Task::kSweep:
      return p == BlockPlace::kDrawer;
    case Task::kSweepLeft:
      return resting_on_desk(s) && s[kBlockPos] <= s0[kBlockPos] - kSweep;
    case Task::kSweepRight:
      return resting_on_desk(s) && s[kBlockPos] >= s0[kBlockPos] + kSweep;
  }
  return false;
}

// --- symbolic rules ---

Symbolic symbolic(const float* s) {
  Symbolic y;
  y.door_open = s[kDoor] >= kDoorSymOpen;
  y.drawer_open = s[kDrawer] >= kDrawerSymOpen;
  y.block = block_place(s);
  return y;
}

bool symbolic_valid(Task t, const Symbolic& y) {
  using B = BlockPlace;
  switch (t) {
    case Task::kOpenSliding:
      return !y.door_open;
    case Task::kCloseSliding:
      return y.door_open;
    case Task::kOpenDrawer:
      return !y.drawer_open;
    case Task::kCloseDrawer:
      return y.drawer_open;
    case Task::kGraspFlat:
      return y.block == B::kFlat;
    case Task::kGraspUpright:
      return y.block == B::kUpright;
    case Task::kGraspLift:
      return y.block == B::kDrawer && y.drawer_open;
    case Task::kKnock:
      return y.block == B::kUpright;
    case Task::kPullOutShelf:
      return y.block == B::kShelf;
    case Task::kPutInShelf:
      return y.block == B::kFlat || y.block == B::kHeld;
    case Task::kPushRed:
    case Task::kPushGreen:
    case Task::kPushBlue:
      return true;
    case Task::kRotateLeft:
    case Task::kRotateRight:
    case Task::kSweepLeft:
    case Task::kSweepRight:
      return y.block == B::kFlat;
    case Task::kSweep:
      return y.block == B::kFlat && y.drawer_open;
  }
  return false;
}

Symbolic symbolic_effect(Task t, const Symbolic& y0) {
  using B = BlockPlace;
  Symbolic y = y0;
  switch (t) {
    case Task::kOpenSliding:
      y.door_open = true;
      break;
    case Task::kCloseSliding:
      y.door_open = false;
      break;
    case Task::kOpenDrawer:
      y.drawer_open = true;
      break;
    case Task::kCloseDrawer:
      y.drawer_open = false;
      break;
    case Task::kGraspFlat:
    case Task::kGraspUpright:
      y.block = B::kHeld;
      break;  // success fires while it is in the hand
    case Task::kGraspLift:
    case Task::kKnock:
    case Task::kPullOutShelf:
      y.block = B::kFlat;
      break;
    case Task::kPutInShelf:
      y.block = B::kShelf;
      break;
    case Task::kSweep:
      y.block = B::kDrawer;
      break;
    default:
      break;  // buttons, rotations and sideways sweeps leave the symbolic scene as it was
  }
  return y;
}

// --- samplers ---

namespace {

// blocks are placed 1 mm above their support: MuJoCo 2.2's box-box test can report a deep
// false penetration for faces that touch exactly, which would launch the block.
constexpr float kSpawnGap = 0.001f;

float uni(Rng& rng, float lo, float hi) { return std::uniform_real_distribution<float>(lo, hi)(rng); }

// the block flat on the open desk, where every flat-block task is valid (sweeps, rotations,
// put_in_shelf) and clear of the neutral gripper's descent path.
void place_flat(Rng& rng, float* s) {
  s[kBlockPos] = uni(rng, -0.18f, 0.30f);
  s[kBlockPos + 1] = uni(rng, -0.15f, 0.05f);
  s[kBlockPos + 2] = kBlockHalfShort + kSpawnGap;
  s[kBlockEuler] = 0.0f;
  s[kBlockEuler + 1] = 0.0f;
  s[kBlockEuler + 2] = uni(rng, -1.5f, 1.5f);
}

}  // namespace

void sample_scene(Rng& rng, const Symbolic& y, float* s) {
  std::fill(s, s + kStateDim, 0.0f);
  const auto& g = neutral_pose();
  std::copy(g.begin(), g.end(), s);
  s[kDoor] = y.door_open ? uni(rng, 0.16f, kDoorTravel) : uni(rng, 0.0f, 0.04f);
  s[kDrawer] = y.drawer_open ? uni(rng, 0.20f, kDrawerTravel) : uni(rng, 0.0f, 0.04f);
  switch (y.block) {
    case BlockPlace::kUpright:
      place_flat(rng, s);
      s[kBlockPos + 2] = kBlockHalfLong + kSpawnGap;
      s[kBlockEuler + 1] = 1.5707963f;
      break;
    case BlockPlace::kShelf:
      s[kBlockPos] = uni(rng, -0.40f, -0.16f);
      s[kBlockPos + 1] = uni(rng, 0.24f, 0.28f);
      s[kBlockPos + 2] = kShelfTopZ + kBlockHalfShort + kSpawnGap;
      s[kBlockEuler + 2] = uni(rng, -0.5f, 0.5f);
      break;
    case BlockPlace::kDrawer:
      // drawer-relative y in [-0.15, -0.11] is out from under the desk once the drawer is open.
      s[kBlockPos] = uni(rng, 0.18f, 0.32f);
      s[kBlockPos + 1] = uni(rng, -0.15f, -0.11f) - s[kDrawer];
      s[kBlockPos + 2] = kDrawerFloorZ + kBlockHalfShort + kSpawnGap;
      // long axis along y, so the fingers close along x and stay clear of the desk edge.
      s[kBlockEuler + 2] = 1.5707963f + uni(rng, -0.4f, 0.4f);
      break;
    case BlockPlace::kHeld:  // no start is held (the gripper is at neutral); realize as flat
    default:
      place_flat(rng, s);
      break;
  }
}

void sample_any_start(Rng& rng, float* s) {
  Symbolic y;
  y.door_open = rng() & 1;
  y.drawer_open = rng() & 1;
  float u = uni(rng, 0.0f, 1.0f);
  y.block = u < 0.5f    ? BlockPlace::kFlat
            : u < 0.65f ? BlockPlace::kUpright
            : u < 0.82f ? BlockPlace::kShelf
                        : BlockPlace::kDrawer;
  sample_scene(rng, y, s);
}

void sample_valid_start(Task t, Rng& rng, float* s) {
  for (int tries = 0; tries < 10000; ++tries) {
    sample_any_start(rng, s);
    if (task_valid(t, s)) return;
  }
  throw std::logic_error("sim: no valid start found for task " + std::string(task_name(t)));
}

namespace {
bool chain_ok(const std::vector<Task>& chain, Symbolic y) {
  for (Task t : chain) {
    if (!symbolic_valid(t, y)) return false;
    y = symbolic_effect(t, y);
  }
  return true;
}
}  // namespace

void sample_chain_start(const std::vector<Task>& chain, Rng& rng, float* s) {
  if (chain.empty()) throw std::invalid_argument("sim: sample_chain_start needs at least one task");
  for (int tries = 0; tries < 10000; ++tries) {
    sample_any_start(rng, s);
    if (task_valid(chain[0], s) && chain_ok(chain, symbolic(s))) return;
  }
  std::string names;
  for (Task t : chain) names += std::string(task_name(t)) + " ";
  throw std::invalid_argument("sim: no start makes this chain valid: " + names);
}

std::vector<std::vector<Task>> enumerate_chains(int n) {
  if (n < 1 || n > 8) throw std::invalid_argument("sim: chain length must be in 1..8");
  // every start scene a reset can produce (no held block at a start).
  std::vector<Symbolic> starts;
  for (int door = 0; door < 2; ++door)
    for (int drawer = 0; drawer < 2; ++drawer)
      for (BlockPlace b : {BlockPlace::kFlat, BlockPlace::kUpright, BlockPlace::kShelf, BlockPlace::kDrawer})
        starts.push_back({door == 1, drawer == 1, b});
  std::vector<std::vector<Task>> out;
  std::vector<Task> cur;
  bool used[kNumTasks] = {};
  std::function<void()> rec = [&]() {
    if (static_cast<int>(cur.size()) == n) {
      for (const Symbolic& y : starts)
        if (chain_ok(cur, y)) {
          out.push_back(cur);
          break;
        }
      return;
    }
    for (int i = 0; i < kNumTasks; ++i) {
      if (used[i]) continue;
      used[i] = true;
      cur.push_back(static_cast<Task>(i));
      rec();
      cur.pop_back();
      used[i] = false;
    }
  };
  rec();
  return out;
}

}  // namespace mcil::sim
