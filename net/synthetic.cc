#include "net/synthetic.h"

namespace mcil::net {

namespace {
// splitmix64: tiny, seedable, good enough for test content.
struct Mix {
  uint64_t s;
  uint64_t next() {
    uint64_t z = (s += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  float uniform() { return static_cast<float>(next() >> 40) / 16777216.0f * 2.0f - 1.0f; }
};
}  // namespace

SyntheticBatch::SyntheticBatch(const proto::Config& cfg, std::string dataset, proto::GoalKind goal, proto::ObsKind obs,
                               int B, int L)
    : dataset_(std::move(dataset)), lim_(batch_limits(cfg)) {
  const int T = lim_.max_t, S = lim_.image_size;
  const size_t BT = static_cast<size_t>(B) * T;
  BatchView& v = view_;
  v.dataset = dataset_;
  v.goal = goal;
  v.obs = obs;
  v.B = B;
  v.T = T;
  lengths_.resize(B);
  actions_.resize(BT * kActionDim);
  if (obs == proto::OBS_STATE) {
    states_.resize(BT * kStateDim);
  } else {
    v.H = v.W = S;
    pixels_.resize(BT * S * S * 3);
    proprio_.resize(BT * kProprioDim);
  }
  switch (goal) {
    case proto::GOAL_STATE:
      goal_state_.resize(static_cast<size_t>(B) * kStateDim);
      break;
    case proto::GOAL_IMAGE:
      v.H = v.W = S;
      goal_image_.resize(static_cast<size_t>(B) * S * S * 3);
      goal_proprio_.resize(static_cast<size_t>(B) * kProprioDim);
      break;
    case proto::GOAL_LANG_TOKENS:
      v.L = L;
      tokens_.resize(static_cast<size_t>(B) * L);
      token_lengths_.resize(B);
      break;
    case proto::GOAL_LANG_EMBEDDING:
      v.E = lim_.embed_dim;
      embeddings_.resize(static_cast<size_t>(B) * v.E);
      break;
    default:
      task_ids_.resize(B);
      break;
  }
  v.lengths = lengths_;
  v.states = states_;
  v.pixels = pixels_;
  v.proprio = proprio_;
  v.actions = actions_;
  v.goal_state = goal_state_;
  v.goal_image = goal_image_;
  v.goal_proprio = goal_proprio_;
  v.tokens = tokens_;
  v.token_lengths = token_lengths_;
  v.embeddings = embeddings_;
  v.task_ids = task_ids_;
  fill(0, 0);
}

void SyntheticBatch::fill(uint64_t seed, uint64_t batch_index) {
  Mix r{seed * 0x100000001b3ull ^ batch_index};
  const int T = view_.T;
  for (auto& l : lengths_) l = 1 + static_cast<int32_t>(r.next() % T);
  for (auto& x : states_) x = r.uniform();
  for (auto& x : proprio_) x = r.uniform();
  for (auto& x : goal_state_) x = r.uniform();
  for (auto& x : goal_proprio_) x = r.uniform();
  for (auto& x : embeddings_) x = r.uniform();
  // bytes in 8-byte strides: pixels dominate and need not be random per byte.
  for (size_t i = 0; i < pixels_.size(); i += 8) {
    const uint64_t w = r.next();
    for (size_t k = 0; k < 8 && i + k < pixels_.size(); ++k) pixels_[i + k] = static_cast<uint8_t>(w >> (8 * k));
  }
  for (size_t i = 0; i < goal_image_.size(); ++i) goal_image_[i] = static_cast<uint8_t>(r.next());
  for (auto& a : actions_) a = static_cast<uint8_t>(r.next() % lim_.action_bins);
  for (auto& t : tokens_) t = static_cast<int32_t>(r.next() % lim_.vocab_size);
  for (auto& n : token_lengths_) n = static_cast<int32_t>(r.next() % (view_.L + 1));
  for (auto& k : task_ids_) k = static_cast<int32_t>(r.next() % kTaskCount);
  view_.loader_seed = seed;
  view_.batch_index = batch_index;
}

}  // namespace mcil::net
