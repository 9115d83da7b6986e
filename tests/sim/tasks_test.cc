// task oracles on hand-made states (a true and a false case for each), names, samplers, chains.
#include "sim/tasks.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <set>

namespace mcil::sim {
namespace {

using S = std::array<float, kStateDim>;

// neutral gripper, door and drawer closed, buttons up, the block flat on the desk at (0.1, -0.05).
S base() {
  S s{};
  std::copy(neutral_pose().begin(), neutral_pose().end(), s.begin());
  s[kBlockPos] = 0.1f;
  s[kBlockPos + 1] = -0.05f;
  s[kBlockPos + 2] = 0.025f;
  return s;
}
S upright() {
  S s = base();
  s[kBlockPos + 2] = 0.05f;
  s[kBlockEuler + 1] = 1.5707963f;
  return s;
}
S on_shelf() {
  S s = base();
  s[kBlockPos] = -0.3f;
  s[kBlockPos + 1] = 0.26f;
  s[kBlockPos + 2] = 0.185f;
  return s;
}
S in_drawer(float drawer) {
  S s = base();
  s[kDrawer] = drawer;
  s[kBlockPos] = 0.25f;
  s[kBlockPos + 1] = -0.13f - drawer;
  s[kBlockPos + 2] = -0.105f;
  return s;
}
bool valid(Task t, const S& s) { return task_valid(t, s.data()); }
bool success(Task t, const S& a, const S& b) { return task_success(t, a.data(), b.data()); }

TEST(Tasks, NamesRoundTrip) {
  std::set<std::string_view> seen;
  for (int i = 0; i < kNumTasks; ++i) {
    Task t = static_cast<Task>(i);
    auto back = task_from_name(task_name(t));
    ASSERT_TRUE(back.has_value()) << task_name(t);
    EXPECT_EQ(*back, t);
    seen.insert(task_name(t));
  }
  EXPECT_EQ(seen.size(), 18u);
  EXPECT_EQ(task_name(Task::kOpenSliding), "open_sliding");
  EXPECT_EQ(task_name(Task::kSweepRight), "sweep_right");
  EXPECT_FALSE(task_from_name("open_the_door").has_value());
}

TEST(Tasks, BlockPlaces) {
  EXPECT_EQ(block_place(base().data()), BlockPlace::kFlat);
  EXPECT_EQ(block_place(upright().data()), BlockPlace::kUpright);
  EXPECT_EQ(block_place(on_shelf().data()), BlockPlace::kShelf);
  EXPECT_EQ(block_place(in_drawer(0.2f).data()), BlockPlace::kDrawer);
  EXPECT_EQ(block_place(in_drawer(0.0f).data()), BlockPlace::kDrawer);
  S held = base();
  held[kBlockPos + 2] = 0.15f;
  held[kGripperPos] = 0.1f;
  held[kGripperPos + 1] = -0.05f;
  held[kGripperPos + 2] = 0.15f;
  EXPECT_EQ(block_place(held.data()), BlockPlace::kHeld);
  S tilted = base();
  tilted[kBlockPos + 2] = 0.04f;
  tilted[kBlockEuler + 1] = 0.8f;  // leaning at 45 deg: neither flat nor upright
  EXPECT_EQ(block_place(tilted.data()), BlockPlace::kOther);
  S fallen = base();
  fallen[kBlockPos + 2] = -0.7f;
  EXPECT_TRUE(scene_lost(fallen.data()));
  EXPECT_FALSE(scene_lost(base().data()));
  EXPECT_FALSE(scene_lost(in_drawer(0.2f).data()));
}

TEST(Tasks, DoorAndDrawer) {
  S closed = base(), open = base();
  open[kDoor] = 0.18f;
  open[kDrawer] = 0.22f;
  EXPECT_TRUE(valid(Task::kOpenSliding, closed));
  EXPECT_FALSE(valid(Task::kOpenSliding, open));
  EXPECT_TRUE(valid(Task::kCloseSliding, open));
  EXPECT_FALSE(valid(Task::kCloseSliding, closed));
  EXPECT_TRUE(success(Task::kOpenSliding, closed, open));
  EXPECT_FALSE(success(Task::kOpenSliding, closed, closed));
  EXPECT_TRUE(success(Task::kCloseSliding, open, closed));
  EXPECT_FALSE(success(Task::kCloseSliding, open, open));
  S half = base();
  half[kDoor] = 0.10f;  // halfway: neither open nor closed
  half[kDrawer] = 0.12f;
  EXPECT_FALSE(success(Task::kOpenSliding, closed, half));
  EXPECT_FALSE(success(Task::kCloseSliding, open, half));
  EXPECT_TRUE(valid(Task::kOpenDrawer, closed));
  EXPECT_FALSE(valid(Task::kOpenDrawer, open));
  EXPECT_TRUE(valid(Task::kCloseDrawer, open));
  EXPECT_FALSE(valid(Task::kCloseDrawer, closed));
  EXPECT_TRUE(success(Task::kOpenDrawer, closed, open));
  EXPECT_FALSE(success(Task::kOpenDrawer, closed, half));
  EXPECT_TRUE(success(Task::kCloseDrawer, open, closed));
  EXPECT_FALSE(success(Task::kCloseDrawer, open, half));
}

TEST(Tasks, Buttons) {
  const Task tasks[3] = {Task::kPushRed, Task::kPushBlue, Task::kPushGreen};  // state order 16, 17, 18
  for (int i = 0; i < 3; ++i) {
    S up = base(), down = base(), other = base();
    down[kRed + i] = 0.014f;
    other[kRed + (i + 1) % 3] = 0.014f;
    EXPECT_TRUE(valid(tasks[i], up));
    EXPECT_FALSE(valid(tasks[i], down));
    EXPECT_TRUE(success(tasks[i], up, down)) << i;
    EXPECT_FALSE(success(tasks[i], up, up)) << i;
    EXPECT_FALSE(success(tasks[i], up, other)) << "another button is not this one, " << i;
  }
}

TEST(Tasks, Grasps) {
  S flat = base(), lifted = base();
  lifted[kBlockPos + 2] = 0.12f;
  std::copy(lifted.begin() + kBlockPos, lifted.begin() + kBlockPos + 3, lifted.begin() + kGripperPos);
  EXPECT_TRUE(valid(Task::kGraspFlat, flat));
  EXPECT_FALSE(valid(Task::kGraspFlat, upright()));
  EXPECT_TRUE(success(Task::kGraspFlat, flat, lifted));
  EXPECT_FALSE(success(Task::kGraspFlat, flat, flat));
  S thrown = lifted;  // high but far from the hand: not a grasp
  thrown[kGripperPos] = -0.3f;
  EXPECT_FALSE(success(Task::kGraspFlat, flat, thrown));

  S up = upright(), up_lifted = upright();
  up_lifted[kBlockPos + 2] = 0.15f;
  std::copy(up_lifted.begin() + kBlockPos, up_lifted.begin() + kBlockPos + 3, up_lifted.begin() + kGripperPos);
  EXPECT_TRUE(valid(Task::kGraspUpright, up));
  EXPECT_FALSE(valid(Task::kGraspUpright, flat));
  EXPECT_TRUE(success(Task::kGraspUpright, up, up_lifted));
  EXPECT_FALSE(success(Task::kGraspUpright, up, up));

  S d = in_drawer(0.22f);
  EXPECT_TRUE(valid(Task::kGraspLift, d));
  EXPECT_FALSE(valid(Task::kGraspLift, in_drawer(0.0f))) << "drawer closed";
  EXPECT_FALSE(valid(Task::kGraspLift, flat));
  S out = d;
  std::copy(flat.begin() + kBlockPos, flat.begin() + kStateDim - 5, out.begin() + kBlockPos);
  EXPECT_TRUE(success(Task::kGraspLift, d, out));
  EXPECT_FALSE(success(Task::kGraspLift, d, d));
}

TEST(Tasks, KnockAndShelf) {
  S up = upright(), fallen = upright();
  fallen[kBlockPos + 2] = 0.025f;
  fallen[kBlockEuler + 1] = 0.0f;
  EXPECT_TRUE(valid(Task::kKnock, up));
  EXPECT_FALSE(valid(Task::kKnock, base()));
  EXPECT_TRUE(success(Task::kKnock, up, fallen));
  EXPECT_FALSE(success(Task::kKnock, up, up));

  S shelf = on_shelf(), desk = base();
  EXPECT_TRUE(valid(Task::kPullOutShelf, shelf));
  EXPECT_FALSE(valid(Task::kPullOutShelf, desk));
  EXPECT_TRUE(success(Task::kPullOutShelf, shelf, desk));
  EXPECT_FALSE(success(Task::kPullOutShelf, shelf, shelf));
  EXPECT_TRUE(valid(Task::kPutInShelf, desk));
  EXPECT_FALSE(valid(Task::kPutInShelf, shelf));
  EXPECT_TRUE(success(Task::kPutInShelf, desk, shelf));
  EXPECT_FALSE(success(Task::kPutInShelf, desk, desk));
}

TEST(Tasks, Rotations) {
  S a = base(), left = base(), right = base(), far = base();
  a[kBlockEuler + 2] = 0.2f;
  left[kBlockEuler + 2] = 1.0f;
  right[kBlockEuler + 2] = -0.6f;
  far[kBlockEuler + 2] = 1.0f;
  far[kBlockPos] += 0.2f;  // turned but carried away
  EXPECT_TRUE(valid(Task::kRotateLeft, a));
  EXPECT_FALSE(valid(Task::kRotateLeft, upright()));
  EXPECT_TRUE(success(Task::kRotateLeft, a, left));
  EXPECT_FALSE(success(Task::kRotateLeft, a, right));
  EXPECT_FALSE(success(Task::kRotateLeft, a, a));
  EXPECT_FALSE(success(Task::kRotateLeft, a, far));
  EXPECT_TRUE(success(Task::kRotateRight, a, right));
  EXPECT_FALSE(success(Task::kRotateRight, a, left));
  // the block is symmetric under a half turn: yaw 0.2 -> 0.2 + pi is no rotation at all.
  S half = base();
  half[kBlockEuler + 2] = 0.2f + 3.14159265f;
  EXPECT_FALSE(success(Task::kRotateLeft, a, half));
  EXPECT_FALSE(success(Task::kRotateRight, a, half));
}

TEST(Tasks, Sweeps) {
  S a = base(), left = base(), right = base(), little = base();
  left[kBlockPos] -= 0.12f;
  right[kBlockPos] += 0.12f;
  little[kBlockPos] -= 0.05f;
  EXPECT_TRUE(valid(Task::kSweepLeft, a));
  EXPECT_TRUE(success(Task::kSweepLeft, a, left));
  EXPECT_FALSE(success(Task::kSweepLeft, a, right));
  EXPECT_FALSE(success(Task::kSweepLeft, a, little));
  EXPECT_TRUE(valid(Task::kSweepRight, a));
  EXPECT_TRUE(success(Task::kSweepRight, a, right));
  EXPECT_FALSE(success(Task::kSweepRight, a, left));
  S edge = base();
  edge[kBlockPos] = 0.5f;  // no room on the right
  EXPECT_FALSE(valid(Task::kSweepRight, edge));

  S open = base();
  open[kDrawer] = 0.22f;
  EXPECT_TRUE(valid(Task::kSweep, open));
  EXPECT_FALSE(valid(Task::kSweep, base())) << "drawer closed";
  EXPECT_TRUE(success(Task::kSweep, open, in_drawer(0.22f)));
  EXPECT_FALSE(success(Task::kSweep, open, open));
}

TEST(Tasks, SamplersGiveValidStartsWithNeutralGripper) {
  Rng rng(11);
  for (int i = 0; i < kNumTasks; ++i) {
    Task t = static_cast<Task>(i);
    for (int k = 0; k < 20; ++k) {
      S s;
      sample_valid_start(t, rng, s.data());
      EXPECT_TRUE(valid(t, s)) << task_name(t);
      for (int j = 0; j < kProprioDim; ++j) EXPECT_EQ(s[j], neutral_pose()[j]);
    }
  }
}

TEST(Tasks, SamplersAreDeterministic) {
  Rng a(5), b(5);
  S x, y;
  for (int k = 0; k < 10; ++k) {
    sample_any_start(a, x.data());
    sample_any_start(b, y.data());
    EXPECT_EQ(x, y);
  }
}

TEST(Chains, EveryChainIsValidStageByStage) {
  for (int n = 2; n <= 3; ++n) {
    auto chains = enumerate_chains(n);
    ASSERT_FALSE(chains.empty());
    EXPECT_TRUE(std::is_sorted(chains.begin(), chains.end()));
    for (const auto& c : chains) {
      ASSERT_EQ(static_cast<int>(c.size()), n);
      std::set<Task> distinct(c.begin(), c.end());
      EXPECT_EQ(distinct.size(), c.size());
    }
  }
  // some pairs the rules must allow and some they must not: knock after grasp_flat is impossible
  // (the block is in the hand, not upright), a task never repeats, sweep needs a flat block on
  // the desk and an open drawer.
  auto c2 = enumerate_chains(2);
  auto has = [&](Task a, Task b) { return std::find(c2.begin(), c2.end(), std::vector<Task>{a, b}) != c2.end(); };
  EXPECT_TRUE(has(Task::kOpenDrawer, Task::kGraspLift));
  EXPECT_TRUE(has(Task::kSweep, Task::kGraspLift));
  EXPECT_TRUE(has(Task::kGraspFlat, Task::kPutInShelf));
  EXPECT_FALSE(has(Task::kGraspFlat, Task::kKnock));
  EXPECT_FALSE(has(Task::kOpenSliding, Task::kOpenSliding));
  EXPECT_FALSE(has(Task::kPutInShelf, Task::kSweep));
  EXPECT_FALSE(has(Task::kCloseDrawer, Task::kSweep));
}

TEST(Chains, ChainStartsMakeEveryStageSymbolicallyValid) {
  Rng rng(2);
  auto chains = enumerate_chains(3);
  for (size_t k = 0; k < chains.size(); k += 97) {
    S s;
    sample_chain_start(chains[k], rng, s.data());
    Symbolic y = symbolic(s.data());
    EXPECT_TRUE(valid(chains[k][0], s));
    for (Task t : chains[k]) {
      ASSERT_TRUE(symbolic_valid(t, y)) << task_name(t);
      y = symbolic_effect(t, y);
    }
  }
  EXPECT_THROW(sample_chain_start({Task::kGraspFlat, Task::kKnock}, rng, S().data()), std::invalid_argument);
}

}  // namespace
}  // namespace mcil::sim
