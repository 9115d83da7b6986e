// random batches and small model dims for the model tests.
#pragma once
#include <algorithm>
#include <cstdint>

#include "model/batch.h"
#include "model/model.h"
#include "nn/params.h"

namespace mcil::model::testing {

// small sizes with every encoder and two layers everywhere (stacking is exercised).
inline ModelDims tiny_dims(bool pixels) {
  ModelDims d;
  d.pixels = pixels;
  d.image_size = 44;  // smallest side that leaves a 2x2 map for the spatial softmax
  d.Hm = 6, d.Hr = 5, d.Hq = 4, d.P = 3, d.G = 4, d.E = 3, d.Dpre = 7, d.M = 2, d.NB = 256;
  d.beta = 0.5f;  // large, so that the KL path weighs in the check
  d.post_layers = 2, d.prior_layers = 2, d.policy_layers = 2, d.goal_layers = 2;
  d.num_tasks = 5, d.vocab = 11;
  for (bool& h : d.has_goal) h = true;
  d.max_B = 3, d.max_T = 5, d.max_L = 4;
  return d;
}

// a batch with random observations, actions, lengths in [2,T] (one sequence full length)
// and the goal of `kind`.
inline Batch random_batch(const ModelDims& d, GoalKind kind, int B, int T, int L, nn::Rng& rng) {
  Batch b;
  b.resize(B, T, d.pixels, d.image_size);
  for (int i = 0; i < B; ++i) b.lengths[i] = i == 0 ? T : 2 + int(rng.next_u64() % (T - 1));
  for (auto& a : b.actions) a = int32_t(rng.next_u64() % d.NB);
  if (d.pixels) {
    for (auto& p : b.pixels) p = uint8_t(rng.next_u64() % 256);
    rng.fill_normal(b.proprio.data(), b.proprio.size());
  } else {
    rng.fill_normal(b.states.data(), b.states.size());
  }
  b.goal = kind;
  switch (kind) {
    case GoalKind::kObs:
      b.fill_obs_goal_from_last();
      break;
    case GoalKind::kLangScratch:
      b.L = L;
      b.tokens.resize(size_t(B) * L);
      b.token_lengths.resize(B);
      for (auto& t : b.tokens) t = int32_t(rng.next_u64() % d.vocab);
      for (int i = 0; i < B; ++i) b.token_lengths[i] = 1 + int(rng.next_u64() % L);
      break;
    case GoalKind::kLangPretrained:
      b.lang_embed.resize(size_t(B) * d.Dpre);
      rng.fill_normal(b.lang_embed.data(), b.lang_embed.size());
      break;
    case GoalKind::kTaskId:
      b.task_ids.resize(B);
      for (auto& t : b.task_ids) t = int32_t(rng.next_u64() % d.num_tasks);
      break;
  }
  return b;
}

}  // namespace mcil::model::testing
