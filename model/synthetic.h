// synthetic play in memory, to show the model learns before the data pipeline exists
// (`mcil train-synthetic`, tests/model/trainer_test.cc).
//
// A toy world with the real observation layout (19 state floats; or 8 proprio + an S x S image
// of a bright square where the gripper is): each episode is one of `tasks` tasks; the
// gripper moves from a random start toward the task's target point at a bounded speed, its
// euler angles and fingers go to task-specific values, and the action at t is the next
// gripper pose (absolute targets, as the playroom's). The block fields hold per-episode noise
// (distractors). Windows are cut from episodes as in relabeled play (length in
// [window_min, window_max], goal = the window's last frame), and language windows carry the
// episode's instruction: two subword ids per task.
#pragma once
#include <cstdint>
#include <vector>

#include "model/batch.h"
#include "nn/params.h"

namespace mcil::model {

struct SyntheticOptions {
  int episodes = 64;  // the whole dataset (small, so that it can be fitted)
  int episode_steps = 40;
  int tasks = 6;
  int window_min = 16, window_max = 32;
  bool pixels = false;
  int image_size = 64;
  uint64_t seed = 1;
};

class SyntheticPlay {
 public:
  explicit SyntheticPlay(const SyntheticOptions& o);
  // fills `b` with B random windows (goal: last frame), in place.
  void sample_goal_batch(Batch& b, int B, nn::Rng& rng) const;
  // fills `b` with B random windows with their episode's instruction (goal: kLangScratch).
  void sample_lang_batch(Batch& b, int B, nn::Rng& rng) const;
  int vocab() const { return 1 + 2 * opt_.tasks; }  // token ids used (0 unused)
  // the instruction of task k (two ids) and the target of task k (8 action floats).
  void instruction(int task, int32_t* ids2) const;
  // action bounds of the toy world: [-1, 1] in every dimension.
  static ActionQuantizer quantizer(int bins);
  const SyntheticOptions& options() const { return opt_; }

 private:
  void window(Batch& b, int row, int episode, int start, int len) const;
  SyntheticOptions opt_;
  std::vector<int> task_;         // [episodes]
  std::vector<float> states_;     // [episodes, steps+1, 19]
  std::vector<int32_t> actions_;  // [episodes, steps, 8] bins
};

}  // namespace mcil::model
