// `mcil run` end to end on a tiny budget: collect, annotate, learn, eval, in a temp directory.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

namespace {

namespace fs = std::filesystem;

// private ipc endpoints under the test's directory: the default tcp ports may be held by a real
// `mcil run` on the same machine, or by the other tests of this file running in parallel.
std::vector<std::string> endpoint_sets(const std::string& d) {
  std::vector<std::string> v;
  for (const char* e : {"batch", "params", "metrics", "results"})
    v.insert(v.end(), {"--set", std::string("net.") + e + "_endpoint=ipc://" + d + "/" + e});
  return v;
}

std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& a : v) s += " " + a;
  return s;
}

TEST(Run, WholePipelineOnTinyBudgetThenResumes) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_run_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string d = dir.string();
  const std::string cmd = std::string(MCIL_BINARY_DIR "/mcil run --minutes 0.1 --episodes-per-task 1") +
                          " --set collect.hours=0.01 --set replay.play_dir=" + d + "/play --set replay.annotations=" + d +
                          "/ann.bin --dir " + d + "/run" + joined(endpoint_sets(d)) + " > " + d + "/log.txt 2>&1";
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
  EXPECT_NE(text.find(", 0 to collect"), std::string::npos) << "collect checks the shards and has nothing to do";
  EXPECT_NE(text.find("--resume"), std::string::npos);
  fs::remove_all(dir);
}

// play collected with other settings is refused with the reason, not trained on; the shards stay.
TEST(Run, RefusesPlayCollectedWithOtherSettings) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_run_mismatch_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string d = dir.string();
  const std::string collect = std::string(MCIL_BINARY_DIR "/mcil collect --out ") + d + "/play --set collect.hours=0.01 > " +
                              d + "/collect.txt 2>&1";
  ASSERT_EQ(std::system(collect.c_str()), 0) << "see " << d << "/collect.txt";
  auto shards = [&] {
    int n = 0;
    for (const auto& e : fs::directory_iterator(d + "/play")) n += e.path().extension() == ".shard";
    return n;
  };
  const int before = shards();
  ASSERT_GT(before, 0);
  const std::string cmd = std::string(MCIL_BINARY_DIR "/mcil run --minutes 0.1 --episodes-per-task 1") +
                          " --set collect.hours=0.01 --set collect.play_speed=1.5 --set replay.play_dir=" + d +
                          "/play --set replay.annotations=" + d + "/ann.bin --dir " + d + "/run" + joined(endpoint_sets(d)) +
                          " > " + d + "/log.txt 2>&1";
  EXPECT_NE(std::system(cmd.c_str()), 0);
  std::ifstream log(d + "/log.txt");
  std::string text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_NE(text.find("collected with other settings"), std::string::npos) << text;
  EXPECT_NE(text.find("modified: play_speed"), std::string::npos) << "the differing field, not only the command line: " << text;
  EXPECT_FALSE(fs::exists(d + "/ann.bin")) << "nothing after collect should have run";
  EXPECT_EQ(shards(), before);
  fs::remove_all(dir);
}

// processes whose command line mentions `needle` (the test's own directory), other than `self`.
int processes_mentioning(const std::string& needle, pid_t self) {
  int n = 0;
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos || std::stoi(name) == self) continue;
    std::ifstream in(e.path() / "cmdline", std::ios::binary);
    std::string cmd((std::istreambuf_iterator<char>(in)), {});
    n += cmd.find(needle) != std::string::npos;
  }
  return n;
}

// a signal sent to the run process alone (a scheduler's SIGTERM, `kill -INT PID`), not to its
// process group as Ctrl-C is: it must still reach the learner (a final checkpoint), stop every
// child, and, for SIGINT only, go on to evaluate.
void signal_run_alone(int sig) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_run_sig" + std::to_string(sig) + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string d = dir.string();
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::setpgid(0, 0);  // its own group, so that nothing but our kill() reaches it
    const std::string out = d + "/log.txt";
    FILE* f = std::fopen(out.c_str(), "w");
    if (f) ::dup2(::fileno(f), 1), ::dup2(::fileno(f), 2);
    std::vector<std::string> args = {"mcil", "run", "--minutes", "10", "--episodes-per-task", "1", "--dir", d + "/run",
                                      "--live-evaluators", "1", "--set", "collect.hours=0.01", "--set",
                                      "replay.play_dir=" + d + "/play", "--set", "replay.annotations=" + d + "/ann.bin",
                                      "--set", "train.checkpoint_every=10"};
    for (const auto& e : endpoint_sets(d)) args.push_back(e);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(MCIL_BINARY_DIR "/mcil", argv.data());
    _exit(127);
  }
  // wait for the learner's first checkpoint
  const auto t0 = std::chrono::steady_clock::now();
  auto have_ckpt = [&] {
    std::error_code ec;
    if (!fs::exists(d + "/run/ckpt", ec)) return false;
    for (const auto& e : fs::directory_iterator(d + "/run/ckpt", ec))
      if (e.path().extension() == ".ckpt") return true;
    return false;
  };
  while (!have_ckpt() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(180))
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  ASSERT_TRUE(have_ckpt()) << "no checkpoint within 180 s; see " << d << "/log.txt";
  ASSERT_GT(processes_mentioning(d, ::getpid()), 3) << "the learner, loaders, live evaluator should be running";
  ASSERT_EQ(::kill(pid, sig), 0);
  int status = 0;
  pid_t got = 0;
  const auto t1 = std::chrono::steady_clock::now();
  while ((got = ::waitpid(pid, &status, WNOHANG)) == 0 && std::chrono::steady_clock::now() - t1 < std::chrono::seconds(120))
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  if (got == 0) {
    ::kill(-pid, SIGKILL);
    ::waitpid(pid, &status, 0);
    FAIL() << "mcil run did not stop within 120 s of the signal; see " << d << "/log.txt";
  }
  ASSERT_TRUE(WIFEXITED(status)) << "mcil run died of signal " << WTERMSIG(status) << "; see " << d << "/log.txt";
  EXPECT_EQ(processes_mentioning(d, ::getpid()), 0) << "children left running after the run exited";
  std::ifstream log(d + "/log.txt");
  const std::string text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_NE(text.find("final checkpoint"), std::string::npos) << "the learner should write a final checkpoint; log:\n" << text;
  if (sig == SIGTERM) {
    EXPECT_EQ(WEXITSTATUS(status), 143);
    EXPECT_FALSE(fs::exists(d + "/run/results.jsonl")) << "SIGTERM stops without evaluating";
  } else {
    EXPECT_EQ(WEXITSTATUS(status), 0) << text;
    EXPECT_TRUE(fs::exists(d + "/run/results.jsonl")) << "SIGINT goes on to the final evaluation";
  }
  fs::remove_all(dir);
}

TEST(Run, SigtermToTheRunProcessAloneStopsEveryChildWithACheckpoint) { signal_run_alone(SIGTERM); }

TEST(Run, SigintToTheRunProcessAloneStopsTrainingThenEvaluates) { signal_run_alone(SIGINT); }

TEST(Run, BadFlagsAreRefused) {
  EXPECT_NE(std::system(MCIL_BINARY_DIR "/mcil run --minutes -1 > /dev/null 2>&1"), 0);
  EXPECT_NE(std::system(MCIL_BINARY_DIR "/mcil run --ranks 0 > /dev/null 2>&1"), 0);
  EXPECT_NE(std::system(MCIL_BINARY_DIR "/mcil run --set model.nope=1 > /dev/null 2>&1"), 0);
}

}  // namespace
