// relabeled play windows (paper Algorithm 2): windows of w in [window_min, window_max] frames
// inside one episode, the last frame taken as the goal. Sampling is uniform over the set of all
// such windows (every (episode, start, length) equally likely), seeded and deterministic.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "replay/shard.h"

namespace mcil::replay {

// a small, fast, platform-independent generator (splitmix64): the same seed gives the same
// windows on every machine and standard library, which std:: distributions do not promise.
class Rng {
 public:
  explicit Rng(uint64_t seed = 0) : s_(seed) {}
  uint64_t next() {
    uint64_t z = (s_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  // uniform in [0, n), n > 0, without modulo bias.
  uint64_t below(uint64_t n) {
    const uint64_t limit = UINT64_MAX - UINT64_MAX % n;
    uint64_t x;
    do x = next();
    while (x >= limit);
    return x % n;
  }
  double uniform() { return double(next() >> 11) * 0x1.0p-53; }  // [0, 1)
  uint64_t state() const { return s_; }
  void set_state(uint64_t s) { s_ = s; }

 private:
  uint64_t s_;
};

// a stream of seeds from several parts, e.g. derive_seed({seed, actor, shard}).
uint64_t derive_seed(std::initializer_list<uint64_t> parts);

// one window of an episode: frames [start, start + length), goal frame start + length - 1.
struct Window {
  int64_t episode = 0;  // index in the ShardSet (or in the episode-length list)
  int32_t start = 0;    // episode-relative first frame
  int32_t length = 0;
  int32_t goal() const { return start + length - 1; }
};

class WindowSampler {
 public:
  // how a window is drawn:
  //   kWindow   uniform over every (episode, start, length) (play: paper Algorithm 2, where a
  //             longer stretch of play holds more behaviour); episodes shorter than window_min
  //             hold no window.
  //   kEpisode  an episode first, each equally likely whatever its length, then a length uniform
  //             in [window_min, min(window_max, T)] and a start uniform in [0, T - length]; an
  //             episode shorter than window_min is one window of its whole length. For
  //             demonstrations: each (demo, instruction) pair is one datum (LangBC), and a short
  //             task's demos are trained on as often as a long task's. Episodes of 0 frames hold none.
  enum class Draw { kWindow, kEpisode };
  // episode_frames[e]: frame count of episode e. throws std::invalid_argument if the bounds are
  // bad or no window fits anywhere.
  WindowSampler(std::vector<int32_t> episode_frames, int window_min, int window_max, uint64_t seed,
                Draw draw = Draw::kWindow);
  // every episode of the set (use a ShardSet of play shards for Algorithm 2).
  WindowSampler(const ShardSet& set, int window_min, int window_max, uint64_t seed);

  // distinct windows (kEpisode: a short episode's whole-length window counts one).
  uint64_t num_windows() const { return total_; }
  // the i-th window of a fixed enumeration (length-major, then episode, then start) of the
  // window_min..window_max windows; kWindow only (std::logic_error otherwise), as sample_distinct.
  Window at(uint64_t i) const;
  // a random window, drawn as `draw` says. No allocation.
  Window sample() { return draw_ == Draw::kWindow ? at(rng_.below(total_)) : sample_episode(); }
  void sample(Window* out, int n) {
    for (int i = 0; i < n; ++i) out[i] = sample();
  }
  // `n` distinct windows, uniformly without replacement (n <= num_windows()), sorted by index.
  std::vector<Window> sample_distinct(uint64_t n);

  int window_min() const { return wmin_; }
  int window_max() const { return wmax_; }
  // the generator state, for resuming a data cursor exactly.
  uint64_t rng_state() const { return rng_.state(); }
  void set_rng_state(uint64_t s) { rng_.set_state(s); }

 private:
  Window sample_episode();

  std::vector<int32_t> frames_;
  int wmin_, wmax_;
  Draw draw_;
  std::vector<int64_t> drawable_;  // kEpisode: the episodes of at least one frame
  // cum_[k]: windows before cell k, cells ordered (length, episode); size L*E + 1.
  std::vector<uint64_t> cum_;
  uint64_t total_ = 0;
  Rng rng_;
};

// frame counts of the set's episodes (WindowSampler's input). With `mode` ("play", "demo"), the
// episodes of other modes count 0 frames, so they hold no window.
std::vector<int32_t> episode_lengths(const ShardSet& set);
std::vector<int32_t> episode_lengths(const ShardSet& set, const std::string& mode);

}  // namespace mcil::replay
