// `mcil run` end to end on a tiny budget: collect, annotate, learn, eval, in a temp directory.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

namespace {

namespace fs = std::filesystem;

TEST(Run, WholePipelineOnTinyBudgetThenResumes) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_run_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string d = dir.string();
  const std::string cmd = std::string(MCIL_BINARY_DIR "/mcil run --minutes 0.1 --episodes-per-task 1") +
                          " --set collect.hours=0.01 --set replay.play_dir=" + d + "/play --set replay.annotations=" + d +
                          "/ann.bin --dir " + d + "/run > " + d + "/log.txt 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << d << "/log.txt";
  // a results line per Multi-18 episode
  std::ifstream in(d + "/run/results.jsonl");
  int lines = 0;
  for (std::string l; std::getline(in, l);) lines += !l.empty();
  EXPECT_EQ(lines, 18);
  ASSERT_TRUE(fs::exists(d + "/ann.bin"));
  // a second run reuses the data and resumes from the checkpoint
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << d << "/log.txt";
  std::ifstream log(d + "/log.txt");
  std::string text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_NE(text.find("using the play shards"), std::string::npos);
  EXPECT_NE(text.find("--resume"), std::string::npos);
  fs::remove_all(dir);
}

TEST(Run, BadFlagsAreRefused) {
  EXPECT_NE(std::system(MCIL_BINARY_DIR "/mcil run --minutes -1 > /dev/null 2>&1"), 0);
  EXPECT_NE(std::system(MCIL_BINARY_DIR "/mcil run --ranks 0 > /dev/null 2>&1"), 0);
  EXPECT_NE(std::system(MCIL_BINARY_DIR "/mcil run --set model.nope=1 > /dev/null 2>&1"), 0);
}

}  // namespace
