#include "model/synthetic.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace mcil::model {

namespace {
constexpr int kBins = 256;
float step_toward(float x, float target, float max_step) { return x + std::clamp(target - x, -max_step, max_step); }
}  // namespace

ActionQuantizer SyntheticPlay::quantizer(int bins) {
  float lo[kActionDim], hi[kActionDim];
  std::fill_n(lo, kActionDim, -1.f);
  std::fill_n(hi, kActionDim, 1.f);
  return ActionQuantizer(lo, hi, bins);
}

SyntheticPlay::SyntheticPlay(const SyntheticOptions& o) : opt_(o) {
  if (o.episodes < 1 || o.tasks < 1 || o.window_min < 2 || o.window_max < o.window_min ||
      o.episode_steps < o.window_min)
    throw std::invalid_argument(
        "SyntheticOptions: need episodes, tasks >= 1 and 2 <= window_min <= window_max, "
        "window_min <= episode_steps");
  const int E = o.episodes, Tn = o.episode_steps;
  const ActionQuantizer q = quantizer(kBins);
  nn::Rng rng(o.seed);
  task_.resize(E);
  states_.assign(size_t(E) * (Tn + 1) * kStateDim, 0.f);
  actions_.assign(size_t(E) * Tn * kActionDim, 0);
  for (int e = 0; e < E; ++e) {
    const int k = e % o.tasks;
    task_[e] = k;
    const double ang = 2 * M_PI * k / o.tasks;
    const float target[kActionDim] = {
        float(0.6 * std::cos(ang)), float(0.6 * std::sin(ang)), k % 2 ? 0.3f : -0.3f, 0.4f * float(k % 3 - 1), 0.f,
        k % 2 ? 0.2f : -0.2f,       k % 2 ? -0.8f : 0.8f,       k % 2 ? -0.8f : 0.8f};
    const float speed[kActionDim] = {0.06f, 0.06f, 0.06f, 0.05f, 0.05f, 0.05f, 0.2f, 0.2f};
    float* s = &states_[size_t(e) * (Tn + 1) * kStateDim];
    float pose[kActionDim];
    for (int d = 0; d < kActionDim; ++d) pose[d] = float(rng.uniform() * 1.6 - 0.8);
    int32_t bins[kActionDim];
    q.quantize(pose, bins);  // start on the action grid, like every later pose
    q.dequantize(bins, pose);
    float distract[kStateDim - kActionDim];
    for (auto& x : distract) x = float(rng.uniform() - 0.5);
    for (int t = 0; t <= Tn; ++t) {
      float* st = s + size_t(t) * kStateDim;
      std::copy_n(pose, kActionDim, st);
      std::copy_n(distract, kStateDim - kActionDim, st + kActionDim);
      if (t == Tn) break;
      float next[kActionDim];
      for (int d = 0; d < kActionDim; ++d) next[d] = step_toward(pose[d], target[d], speed[d]);
      int32_t* a = &actions_[(size_t(e) * Tn + t) * kActionDim];
      q.quantize(next, a);
      q.dequantize(a, pose);
    }
  }
}

void SyntheticPlay::instruction(int task, int32_t* ids2) const {
  ids2[0] = 1 + task;
  ids2[1] = 1 + opt_.tasks + task;
}

void SyntheticPlay::window(Batch& b, int row, int e, int start, int len) const {
  const int Tn = opt_.episode_steps, T = b.T;
  b.lengths[row] = len;
  for (int t = 0; t < T; ++t) {
    const int src = start + std::min(t, len - 1);  // padding repeats the last frame (ignored)
    const float* st = &states_[(size_t(e) * (Tn + 1) + src) * kStateDim];
    const int32_t* a = &actions_[(size_t(e) * Tn + src) * kActionDim];
    std::copy_n(a, kActionDim, &b.actions[(size_t(row) * T + t) * kActionDim]);
    if (!opt_.pixels) {
      std::copy_n(st, kStateDim, &b.states[(size_t(row) * T + t) * kStateDim]);
      continue;
    }
    std::copy_n(st, kProprioDim, &b.proprio[(size_t(row) * T + t) * kProprioDim]);
    // a dark frame with a bright 5x5 square at the gripper's (x, y)
    const int S = opt_.image_size;
    uint8_t* img = &b.pixels[(size_t(row) * T + t) * S * S * 3];
    std::fill_n(img, size_t(S) * S * 3, uint8_t(30));
    const int cx = std::clamp(int((st[0] + 1) * 0.5f * (S - 1)), 2, S - 3);
    const int cy = std::clamp(int((1 - st[1]) * 0.5f * (S - 1)), 2, S - 3);
    for (int y = cy - 2; y <= cy + 2; ++y)
      for (int x = cx - 2; x <= cx + 2; ++x) {
        uint8_t* px = img + (size_t(y) * S + x) * 3;
        px[0] = 230, px[1] = uint8_t(128 + 100 * st[2]), px[2] = 60;
      }
  }
}

void SyntheticPlay::sample_goal_batch(Batch& b, int B, nn::Rng& rng) const {
  b.resize(B, opt_.window_max, opt_.pixels, opt_.image_size);
  const int Tn = opt_.episode_steps;
  for (int i = 0; i < B; ++i) {
    const int e = int(rng.next_u64() % opt_.episodes);
    const int hi = std::min(opt_.window_max, Tn);
    const int len = opt_.window_min + int(rng.next_u64() % (hi - opt_.window_min + 1));
    const int start = int(rng.next_u64() % (Tn - len + 1));
    window(b, i, e, start, len);
  }
  b.fill_obs_goal_from_last();
}

void SyntheticPlay::sample_lang_batch(Batch& b, int B, nn::Rng& rng) const {
  b.resize(B, opt_.window_max, opt_.pixels, opt_.image_size);
  b.goal = GoalKind::kLangScratch;
  b.L = 2;
  b.tokens.resize(size_t(B) * 2);
  b.token_lengths.assign(B, 2);
  const int Tn = opt_.episode_steps;
  for (int i = 0; i < B; ++i) {
    const int e = int(rng.next_u64() % opt_.episodes);
    const int hi = std::min(opt_.window_max, Tn);
    const int len = opt_.window_min + int(rng.next_u64() % (hi - opt_.window_min + 1));
    // language windows start at the episode's start: the instruction says where it goes
    window(b, i, e, 0, len);
    instruction(task_[e], &b.tokens[size_t(i) * 2]);
  }
}

}  // namespace mcil::model
