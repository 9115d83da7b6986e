#include "replay/windows.h"

#include <algorithm>
#include <set>
#include <stdexcept>
#include <string>

namespace mcil::replay {

uint64_t derive_seed(std::initializer_list<uint64_t> parts) {
  // each part is mixed through splitmix64 so that (1, 2) and (2, 1) give unrelated seeds.
  uint64_t h = 0x6a09e667f3bcc909ull;
  for (uint64_t p : parts) {
    Rng r(h ^ (p * 0x9e3779b97f4a7c15ull + 0x632be59bd9b4e019ull));
    h = r.next();
  }
  return h;
}

std::vector<int32_t> episode_lengths(const ShardSet& set) {
  std::vector<int32_t> v(set.num_episodes());
  for (size_t e = 0; e < v.size(); ++e) v[e] = set.episode(e).frames;
  return v;
}

std::vector<int32_t> episode_lengths(const ShardSet& set, const std::string& mode) {
  std::vector<int32_t> v = episode_lengths(set);
  for (size_t e = 0; e < v.size(); ++e)
    if (set.episode_meta(e).mode() != mode) v[e] = 0;
  return v;
}

WindowSampler::WindowSampler(std::vector<int32_t> episode_frames, int window_min, int window_max, uint64_t seed,
                             Draw draw)
    : frames_(std::move(episode_frames)), wmin_(window_min), wmax_(window_max), draw_(draw), rng_(seed) {
  if (wmin_ < 1 || wmax_ < wmin_)
    throw std::invalid_argument("window lengths [" + std::to_string(wmin_) + ", " + std::to_string(wmax_) +
                                "] are not a range >= 1");
  const size_t E = frames_.size();
  const size_t L = static_cast<size_t>(wmax_ - wmin_ + 1);
  cum_.assign(L * E + 1, 0);
  uint64_t c = 0;
  for (size_t l = 0; l < L; ++l) {
    const int w = wmin_ + static_cast<int>(l);
    for (size_t e = 0; e < E; ++e) {
      cum_[l * E + e] = c;
      c += frames_[e] >= w ? uint64_t(frames_[e] - w + 1) : 0;  // starts 0 .. T_e - w
    }
  }
  cum_[L * E] = c;
  total_ = c;
  if (draw_ == Draw::kEpisode)
    for (size_t e = 0; e < E; ++e) {
      if (frames_[e] > 0) drawable_.push_back(int64_t(e));
      if (frames_[e] > 0 && frames_[e] < wmin_) ++total_;  // its whole length
    }
  if (total_ == 0)
    throw std::invalid_argument("no window of " + std::to_string(wmin_) + ".." + std::to_string(wmax_) +
                                " frames fits in any of " + std::to_string(E) + " episode(s)");
}

WindowSampler::WindowSampler(const ShardSet& set, int window_min, int window_max, uint64_t seed)
    : WindowSampler(episode_lengths(set), window_min, window_max, seed) {}

Window WindowSampler::sample_episode() {
  Window w;
  w.episode = drawable_[rng_.below(drawable_.size())];
  const int32_t T = frames_[size_t(w.episode)];
  const int32_t hi = std::min<int32_t>(wmax_, T), lo = std::min<int32_t>(wmin_, hi);
  w.length = lo + int32_t(rng_.below(uint64_t(hi - lo + 1)));
  w.start = int32_t(rng_.below(uint64_t(T - w.length + 1)));
  return w;
}

Window WindowSampler::at(uint64_t i) const {
  if (draw_ != Draw::kWindow) throw std::logic_error("WindowSampler::at: an episode-first sampler has no enumeration");
  if (i >= total_) throw std::out_of_range("window " + std::to_string(i) + " of " + std::to_string(total_));
  // the last cell whose first window is <= i; empty cells share their start with the next one,
  // so upper_bound - 1 lands on the non-empty cell that holds i.
  const size_t k = static_cast<size_t>(std::upper_bound(cum_.begin(), cum_.end(), i) - cum_.begin()) - 1;
  const size_t E = frames_.size();
  Window w;
  w.length = wmin_ + static_cast<int32_t>(k / E);
  w.episode = static_cast<int64_t>(k % E);
  w.start = static_cast<int32_t>(i - cum_[k]);
  return w;
}

std::vector<Window> WindowSampler::sample_distinct(uint64_t n) {
  if (n > total_)
    throw std::invalid_argument("asked for " + std::to_string(n) + " distinct windows of " + std::to_string(total_));
  // Floyd's algorithm: n draws, each a uniform subset member, no rejection loops.
  std::set<uint64_t> chosen;
  for (uint64_t j = total_ - n; j < total_; ++j) {
    const uint64_t t = rng_.below(j + 1);
    if (!chosen.insert(t).second) chosen.insert(j);
  }
  std::vector<Window> out;
  out.reserve(n);
  for (uint64_t i : chosen) out.push_back(at(i));
  return out;
}

}  // namespace mcil::replay
