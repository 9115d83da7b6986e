// LogLimiter: at most N lines of a kind a minute, and the next line let through says how many
// were held back.
#include "common/log.h"

#include <gtest/gtest.h>

#include <string>

namespace mcil {
namespace {

using namespace std::chrono_literals;

TEST(LogLimiter, LetsThroughNPerMinuteAndCountsTheRest) {
  LogLimiter lim(3);
  const auto t0 = LogLimiter::Clock::now();
  int let = 0;
  for (int i = 0; i < 1000; ++i) let += lim.allow(t0 + std::chrono::milliseconds(i));
  EXPECT_EQ(let, 3);
  EXPECT_FALSE(lim.allow(t0 + 59s)) << "still the first minute";
  ASSERT_TRUE(lim.allow(t0 + 61s)) << "a new minute";
  const std::string note = lim.held_back();
  EXPECT_NE(note.find("998 more"), std::string::npos) << note;
  EXPECT_NE(note.find("at most 3 a minute"), std::string::npos) << note;
  EXPECT_EQ(lim.held_back(), "") << "the count starts again";
  EXPECT_TRUE(lim.allow(t0 + 62s));
  EXPECT_TRUE(lim.allow(t0 + 63s));
  EXPECT_FALSE(lim.allow(t0 + 64s)) << "three in the second minute";
}

}  // namespace
}  // namespace mcil
