// a fresh directory per test case, removed afterwards: <tmp>/<prefix>_<pid>_<test name>.
#pragma once
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

namespace mcil::testing {

struct TempDir {
  std::filesystem::path p;
  explicit TempDir(const std::string& prefix) {
    p = std::filesystem::temp_directory_path() / (prefix + "_" + std::to_string(::getpid()) + "_" +
                                                  ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(p);
    std::filesystem::create_directories(p);
  }
  ~TempDir() { std::filesystem::remove_all(p); }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string operator/(const std::string& n) const { return (p / n).string(); }
};

}  // namespace mcil::testing
