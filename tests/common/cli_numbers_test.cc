// numbers from config files, --set and flags through the binary: NaN and infinity are refused
// before anything runs, naming the field or the flag.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "tests/common/run_mcil.h"

namespace {

using mcil::testing::CmdOut;
CmdOut run(const std::string& args) { return mcil::testing::run_mcil(args); }

std::string tmp(const std::string& name) {
  auto dir = std::filesystem::temp_directory_path() / ("mcil_cli_numbers_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

TEST(CliNumbers, ConfigFileWithNonFiniteNumbersIsRefused) {
  const std::string p = tmp("nan.pbtxt");
  {
    std::ofstream f(p);
    f << "collect { hours: nan }\ntrain { lr: inf }\n";
  }
  const CmdOut r = run("config --config " + p);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("collect.hours"), std::string::npos) << r.out;
}

TEST(CliNumbers, SetWithNonFiniteValueIsRefused) {
  for (const std::string set : {"train.lr=nan", "train.lr=inf", "collect.hours=-inf"}) {
    const CmdOut r = run("config --set " + set);
    EXPECT_EQ(r.rc, 1) << set << ": " << r.out;
    EXPECT_NE(r.out.find(set.substr(0, set.find('='))), std::string::npos) << r.out;
  }
}

// `--minutes nan` once meant "no time budget".
TEST(CliNumbers, NanMinutesIsRefused) {
  const CmdOut r = run("learn --minutes nan --play " + tmp("no-play") + " --annotations " + tmp("no.bin") +
                       " --checkpoint-dir " + tmp("ckpt"));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("--minutes"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("'nan'"), std::string::npos) << r.out;
}

}  // namespace
