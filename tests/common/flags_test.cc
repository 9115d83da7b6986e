// the command-line parser: number flags take finite numbers only.
#include "common/flags.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace mcil {
namespace {

// a "learn" command with a --minutes flag, parsed from `args`.
Flags parsed(std::vector<std::string> args) {
  Flags f("learn", "test");
  f.add("minutes", "", "wall time");
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  EXPECT_TRUE(f.parse(int(argv.size()), argv.data()));
  return f;
}

// stod reads "nan" and "inf" (`--minutes nan` once meant "no time budget"): refused, naming the flag.
TEST(Flags, NonFiniteNumbersAreRefusedNamingTheFlag) {
  for (const std::string v : {"nan", "NaN", "-nan", "inf", "-inf", "infinity", "1e999", "2x"}) {
    const Flags f = parsed({"--minutes", v});
    try {
      f.f64("minutes");
      ADD_FAILURE() << "--minutes " << v << " accepted";
    } catch (const FlagError& e) {
      EXPECT_NE(std::string(e.what()).find("--minutes"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("'" + v + "'"), std::string::npos) << e.what();
    }
  }
  EXPECT_DOUBLE_EQ(parsed({"--minutes=2.5"}).f64("minutes"), 2.5);
  EXPECT_DOUBLE_EQ(parsed({"--minutes", "-1e3"}).f64("minutes"), -1000.0);
}

}  // namespace
}  // namespace mcil
