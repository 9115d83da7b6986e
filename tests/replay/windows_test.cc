#include "replay/windows.h"

#include <gtest/gtest.h>

#include <map>
#include <set>
#include <tuple>

namespace mcil::replay {
namespace {

// counts the windows of lengths [lo, hi] in episodes of the given lengths, by brute force.
uint64_t brute_count(const std::vector<int32_t>& frames, int lo, int hi) {
  uint64_t n = 0;
  for (int w = lo; w <= hi; ++w)
    for (int32_t T : frames)
      for (int s = 0; s + w <= T; ++s) ++n;
  return n;
}

TEST(Windows, EnumerationCoversEveryWindowOnceWithinBounds) {
  const std::vector<int32_t> frames = {40, 5, 16, 33, 0, 17};
  WindowSampler ws(frames, 16, 32, 1);
  ASSERT_EQ(ws.num_windows(), brute_count(frames, 16, 32));
  std::set<std::tuple<int64_t, int, int>> seen;
  for (uint64_t i = 0; i < ws.num_windows(); ++i) {
    const Window w = ws.at(i);
    ASSERT_GE(w.length, 16);
    ASSERT_LE(w.length, 32);
    ASSERT_GE(w.start, 0);
    ASSERT_LE(w.start + w.length, frames[w.episode]) << "window leaves episode " << w.episode;
    EXPECT_EQ(w.goal(), w.start + w.length - 1);
    EXPECT_TRUE(seen.insert({w.episode, w.start, w.length}).second) << "window enumerated twice";
  }
  EXPECT_THROW(ws.at(ws.num_windows()), std::out_of_range);
  // episodes 1 (5 frames) and 4 (empty) hold no window
  for (auto& [e, s, l] : seen) EXPECT_TRUE(e != 1 && e != 4);
}

TEST(Windows, SamplingIsDeterministicPerSeedAndResumable) {
  const std::vector<int32_t> frames = {100, 60};
  WindowSampler a(frames, 16, 32, 42), b(frames, 16, 32, 42), c(frames, 16, 32, 43);
  int differ = 0;
  for (int i = 0; i < 100; ++i) {
    const Window x = a.sample(), y = b.sample(), z = c.sample();
    EXPECT_EQ(std::tie(x.episode, x.start, x.length), std::tie(y.episode, y.start, y.length));
    differ += std::tie(x.episode, x.start, x.length) != std::tie(z.episode, z.start, z.length);
  }
  EXPECT_GT(differ, 50);
  const uint64_t st = a.rng_state();
  const Window next = a.sample();
  b.set_rng_state(st);
  const Window again = b.sample();
  EXPECT_EQ(std::tie(next.episode, next.start, next.length), std::tie(again.episode, again.start, again.length));
}

TEST(Windows, SamplingIsUniformOverWindows) {
  // two episodes: 20 frames (windows of 16..18: 5+4+3 = 12) and 17 frames (2+1 = 3).
  const std::vector<int32_t> frames = {20, 17};
  WindowSampler ws(frames, 16, 18, 7);
  ASSERT_EQ(ws.num_windows(), 15u);
  std::map<std::tuple<int64_t, int, int>, int> hist;
  const int n = 150000;
  for (int i = 0; i < n; ++i) {
    const Window w = ws.sample();
    ++hist[{w.episode, w.start, w.length}];
  }
  ASSERT_EQ(hist.size(), 15u);
  for (auto& [k, c] : hist) EXPECT_NEAR(double(c) / n, 1.0 / 15, 0.006);  // ~6 sigma
}

// Draw::kEpisode (demonstrations): every episode equally likely whatever its length, a short
// one (under window_min) is one window of its whole length, an empty one holds none; within an
// episode the length is uniform over what fits, the start uniform for that length.
TEST(Windows, EpisodeDrawWeighsEpisodesAlikeAndTakesShortOnesWhole) {
  const std::vector<int32_t> frames = {200, 10, 0, 18};
  WindowSampler ws(frames, 16, 20, 5, WindowSampler::Draw::kEpisode);
  EXPECT_EQ(ws.num_windows(), brute_count({200, 18}, 16, 20) + 1);  // + the 10-frame episode, whole
  std::map<int64_t, int> per_episode;
  std::map<int, int> lengths_of_0, lengths_of_3;
  const int n = 120000;
  for (int i = 0; i < n; ++i) {
    const Window w = ws.sample();
    ++per_episode[w.episode];
    ASSERT_GE(w.start, 0);
    ASSERT_LE(w.start + w.length, frames[size_t(w.episode)]) << "window leaves episode " << w.episode;
    if (w.episode == 1) {
      ASSERT_EQ(std::tie(w.start, w.length), std::make_tuple(0, 10)) << "a short episode is taken whole";
    }
    if (w.episode == 0) ++lengths_of_0[w.length];
    if (w.episode == 3) ++lengths_of_3[w.length];
  }
  ASSERT_EQ(per_episode.size(), 3u) << "the empty episode holds no window";
  for (int64_t e : {0, 1, 3}) EXPECT_NEAR(double(per_episode[e]) / n, 1.0 / 3, 0.01) << "episode " << e;
  ASSERT_EQ(lengths_of_0.size(), 5u);  // 16..20
  for (auto& [l, c] : lengths_of_0) EXPECT_NEAR(double(c) / per_episode[0], 1.0 / 5, 0.02) << l;
  ASSERT_EQ(lengths_of_3.size(), 3u);  // 16..18: no longer window fits 18 frames
  EXPECT_THROW(ws.at(0), std::logic_error);
  EXPECT_THROW(WindowSampler(std::vector<int32_t>{0, 0}, 16, 20, 5, WindowSampler::Draw::kEpisode),
               std::invalid_argument);
}

TEST(Windows, DistinctSampleHasNoRepeats) {
  WindowSampler ws(std::vector<int32_t>{50, 50}, 16, 32, 3);
  auto v = ws.sample_distinct(200);
  ASSERT_EQ(v.size(), 200u);
  std::set<std::tuple<int64_t, int, int>> s;
  for (auto& w : v) s.insert({w.episode, w.start, w.length});
  EXPECT_EQ(s.size(), 200u);
  EXPECT_EQ(ws.sample_distinct(ws.num_windows()).size(), ws.num_windows());
  EXPECT_THROW(ws.sample_distinct(ws.num_windows() + 1), std::invalid_argument);
}

TEST(Windows, BadBoundsOrNoFittingWindowAreErrors) {
  EXPECT_THROW(WindowSampler(std::vector<int32_t>{100}, 0, 5, 1), std::invalid_argument);
  EXPECT_THROW(WindowSampler(std::vector<int32_t>{100}, 8, 4, 1), std::invalid_argument);
  EXPECT_THROW(WindowSampler(std::vector<int32_t>{10, 15}, 16, 32, 1), std::invalid_argument);
  EXPECT_THROW(WindowSampler(std::vector<int32_t>{}, 16, 32, 1), std::invalid_argument);
}

TEST(Windows, DerivedSeedsDependOnOrderAndValues) {
  EXPECT_EQ(derive_seed({1, 2, 3}), derive_seed({1, 2, 3}));
  EXPECT_NE(derive_seed({1, 2}), derive_seed({2, 1}));
  EXPECT_NE(derive_seed({1, 0}), derive_seed({1}));
  EXPECT_NE(derive_seed({1, 2, 3}), derive_seed({1, 2, 4}));
}

}  // namespace
}  // namespace mcil::replay
