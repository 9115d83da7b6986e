// `mcil run` end to end on a tiny budget: collect, annotate, learn, eval, in a temp directory.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "replay/annotations.h"
#include "tests/common/processes.h"
#include "tests/common/run_mcil.h"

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

// the steps of the learner's checkpoints in `dir` by their names (learner/checkpoints.h:
// ckpt-<step, 9 digits>.ckpt), ascending; empty when there are none.
std::vector<int64_t> checkpoint_steps(const std::string& dir) {
  std::vector<int64_t> steps;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.size() == 5 + 9 + 5 && n.rfind("ckpt-", 0) == 0 && n.compare(14, 5, ".ckpt") == 0 &&
        n.find_first_not_of("0123456789", 5) == 14)
      steps.push_back(std::stoll(n.substr(5, 9)));
  }
  std::sort(steps.begin(), steps.end());
  return steps;
}

// the number after the first `key` in `text` (e.g. "rank 0: " -> the steps this learner ran); -1
// when `key` is not there.
int64_t number_after(const std::string& text, const std::string& key) {
  const size_t at = text.find(key);
  if (at == std::string::npos || at + key.size() >= text.size()) return -1;
  const size_t from = at + key.size();
  const size_t end = text.find_first_not_of("0123456789", from);
  if (end == from) return -1;
  return std::stoll(text.substr(from, end == std::string::npos ? std::string::npos : end - from));
}

TEST(Run, WholePipelineOnTinyBudgetThenResumes) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_run_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string d = dir.string();
  const std::string cmd = std::string(MCIL_BINARY_DIR "/mcil run --minutes 0.1 --episodes-per-task 1") +
                          " --set collect.hours=0.01 --set replay.play_dir=" + d +
                          "/play --set replay.annotations=" + d + "/ann.bin --dir " + d + "/run" +
                          joined(endpoint_sets(d)) + " > " + d + "/log.txt 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << d << "/log.txt";
  // a results line per Multi-18 episode
  std::ifstream in(d + "/run/results.jsonl");
  int lines = 0;
  for (std::string l; std::getline(in, l);) lines += !l.empty();
  EXPECT_EQ(lines, 18);
  ASSERT_TRUE(fs::exists(d + "/ann.bin"));
  // authenticated by default: the run made a key pair per role in a directory only this user can
  // enter, and gave every child it started that directory (the learner then trained on the loaders'
  // batches, over CURVE: its checkpoints below are of steps > 0)
  const std::string keys = d + "/run/keys";
  EXPECT_EQ(fs::status(keys).permissions() & fs::perms::all, fs::perms::owner_all) << keys << " is not mode 0700";
  for (const char* role : {"learner", "dashboard", "loader", "evaluator"})
    for (const char* ext : {".pub", ".secret"}) {
      const std::string f = keys + "/" + role + ext;
      EXPECT_TRUE(fs::exists(f)) << f;
      EXPECT_EQ(fs::status(f).permissions() & (fs::perms::group_all | fs::perms::others_all), fs::perms::none) << f;
    }
  {
    // "run: <mcil binary> <command> ..." for every child (deploy/run.cc spawn_logged)
    const std::string exe = fs::canonical(MCIL_BINARY_DIR "/mcil").string() + " ";
    std::ifstream first_log(d + "/log.txt");
    int children = 0;
    bool learn = false, loader = false, live = false;
    for (std::string line; std::getline(first_log, line);) {
      if (line.find("run: ") == std::string::npos || line.find(exe) == std::string::npos) continue;
      ++children;
      learn |= line.find(exe + "learn ") != std::string::npos;
      loader |= line.find(exe + "loader ") != std::string::npos;
      live |= line.find(exe + "eval ") != std::string::npos && line.find(" --live ") != std::string::npos;
      EXPECT_NE(line.find("--set net.curve_key_dir=" + keys), std::string::npos)
          << "a child without the keys: " << line;
    }
    EXPECT_GE(children, 6) << "collect, annotate, the loaders, the live evaluator, learn and eval";
    EXPECT_TRUE(learn && loader && live) << "learn " << learn << ", loader " << loader << ", eval --live " << live;
  }
  // what the first run's learner left: its checkpoints (the newest is the one a rerun resumes
  // from) and its metrics file (<checkpoint dir>/metrics.tsv)
  const std::string ckdir = d + "/run/ckpt", metrics = ckdir + "/metrics.tsv";
  const std::vector<int64_t> first = checkpoint_steps(ckdir);
  ASSERT_FALSE(first.empty()) << "the first run left no checkpoint in " << ckdir;
  const int64_t at = first.back();
  ASSERT_GT(at, 0);
  auto read_all = [](const std::string& path) {
    std::ifstream f(path);
    return std::string((std::istreambuf_iterator<char>(f)), {});
  };
  const std::string metrics_before = read_all(metrics);
  ASSERT_FALSE(metrics_before.empty()) << "no metrics file " << metrics;

  // a second run reuses the data and resumes from the checkpoint. The log's "--resume" proves
  // nothing: the echoed command line has it, and so does the learner's "--resume: no checkpoint
  // ..., starting from step 0". What shows a resume is the learner's own count of its steps.
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << d << "/log.txt";
  std::ifstream log(d + "/log.txt");
  std::string text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_NE(text.find("using the play shards"), std::string::npos);
  EXPECT_NE(text.find(", 0 to collect"), std::string::npos) << "collect checks the shards and has nothing to do";
  char name[32];
  std::snprintf(name, sizeof name, "ckpt-%09lld.ckpt", static_cast<long long>(at));
  EXPECT_NE(text.find("/run/ckpt/" + std::string(name) + " at step " + std::to_string(at)), std::string::npos)
      << "the learner should say it resumed from the first run's newest checkpoint (step " << at << "):\n"
      << text;
  // learner/learn.cc: "[learner] rank 0: <steps this process ran> steps in ...", then "final checkpoint:
  // <path> (step <last>)". Resumed at `at`, its first step is at + 1 and its last at + ran; a
  // rerun that started again from step 0 has last == ran.
  const int64_t ran = number_after(text, "[learner] rank 0: ");
  const size_t fc = text.find("final checkpoint: ");
  const int64_t last_step = fc == std::string::npos ? -1 : number_after(text.substr(fc), " (step ");
  ASSERT_GE(ran, 1) << "the rerun's learner trained no step in its budget:\n" << text;
  ASSERT_GE(last_step, 0) << "no \"final checkpoint: ... (step N)\" line:\n" << text;
  EXPECT_EQ(last_step - ran, at) << "the rerun's first step should be " << at + 1 << " (resumed at " << at << "), not "
                                 << last_step - ran + 1 << ":\n"
                                 << text;
  const std::vector<int64_t> second = checkpoint_steps(ckdir);
  ASSERT_FALSE(second.empty());
  EXPECT_EQ(second.back(), last_step) << "the newest checkpoint is the rerun's last step";
  EXPECT_GT(second.back(), at);
  // the metrics file is appended to (a restart from step 0 opens it afresh), and every row the
  // rerun added is of a step after the checkpoint's
  const std::string metrics_after = read_all(metrics);
  EXPECT_EQ(metrics_after.compare(0, metrics_before.size(), metrics_before), 0)
      << "the first run's rows were rewritten:\n"
      << metrics_after;
  if (metrics_after.size() > metrics_before.size()) {
    std::istringstream rows(metrics_after.substr(metrics_before.size()));
    for (std::string row; std::getline(rows, row);) {
      if (!row.empty()) {
        EXPECT_GT(std::stoll(row), at) << "a row of the rerun before its checkpoint: " << row;
      }
    }
  }
  fs::remove_all(dir);
}

// play collected with other settings is refused with the reason, not trained on; the shards stay.
TEST(Run, RefusesPlayCollectedWithOtherSettings) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_run_mismatch_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string d = dir.string();
  const std::string collect = std::string(MCIL_BINARY_DIR "/mcil collect --out ") + d +
                              "/play --set collect.hours=0.01 > " + d + "/collect.txt 2>&1";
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
                          "/play --set replay.annotations=" + d + "/ann.bin --dir " + d + "/run" +
                          joined(endpoint_sets(d)) + " > " + d + "/log.txt 2>&1";
  // exit 1 (collect's refusal, reported by run), not a crash: a signal reads as 128 + it
  EXPECT_EQ(mcil::testing::run_shell(cmd).rc, 1);
  std::ifstream log(d + "/log.txt");
  std::string text((std::istreambuf_iterator<char>(log)), {});
  EXPECT_NE(text.find("collected with other settings"), std::string::npos) << text;
  EXPECT_NE(text.find("modified: play_speed"), std::string::npos)
      << "the differing field, not only the command line: " << text;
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
  const fs::path dir =
      fs::temp_directory_path() / ("mcil_run_sig" + std::to_string(sig) + "_" + std::to_string(::getpid()));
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
    std::vector<std::string> args = {"mcil",
                                     "run",
                                     "--minutes",
                                     "10",
                                     "--episodes-per-task",
                                     "1",
                                     "--dir",
                                     d + "/run",
                                     "--live-evaluators",
                                     "1",
                                     "--set",
                                     "collect.hours=0.01",
                                     "--set",
                                     "replay.play_dir=" + d + "/play",
                                     "--set",
                                     "replay.annotations=" + d + "/ann.bin",
                                     "--set",
                                     "train.checkpoint_every=10"};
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
  while ((got = ::waitpid(pid, &status, WNOHANG)) == 0 &&
         std::chrono::steady_clock::now() - t1 < std::chrono::seconds(120))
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
  EXPECT_NE(text.find("final checkpoint"), std::string::npos) << "the learner should write a final checkpoint; log:\n"
                                                              << text;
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

// `mcil run` with `args` (after "mcil run") as a child in its own process group, output to `log`.
pid_t spawn_run(const std::vector<std::string>& args, const std::string& log) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::setpgid(0, 0);  // its own group: nothing but our kill() reaches it, and we can clean it up
    FILE* f = std::fopen(log.c_str(), "w");
    if (f) ::dup2(::fileno(f), 1), ::dup2(::fileno(f), 2);
    std::vector<std::string> all = {"mcil", "run"};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(MCIL_BINARY_DIR "/mcil", argv.data());
    _exit(127);
  }
  return pid;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// SIGKILL to `mcil run` (the OOM killer, a scheduler's hard kill) cannot be caught: its children
// are told by the kernel (PR_SET_PDEATHSIG: SIGTERM) and stop on their own. Before, the learner,
// both loaders, the live evaluator and the dashboard went on running under init.
TEST(Run, SigkillLeavesNoChildRunning) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_run_sigkill_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string d = dir.string();
  std::vector<std::string> args = {"--minutes",
                                   "10",
                                   "--episodes-per-task",
                                   "1",
                                   "--dir",
                                   d + "/run",
                                   "--live-evaluators",
                                   "1",
                                   "--dashboard",
                                   "plain",
                                   "--set",
                                   "collect.hours=0.01",
                                   "--set",
                                   "replay.play_dir=" + d + "/play",
                                   "--set",
                                   "replay.annotations=" + d + "/ann.bin"};
  for (const auto& e : endpoint_sets(d)) args.push_back(e);
  const pid_t pid = spawn_run(args, d + "/log.txt");
  ASSERT_GT(pid, 0);
  // the run, two loaders, the live evaluator, the dashboard and (started last) the learner
  const auto t0 = std::chrono::steady_clock::now();
  while ((mcil::testing::pids_with_arg(d, "learn").empty() || processes_mentioning(d, ::getpid()) < 6) &&
         std::chrono::steady_clock::now() - t0 < std::chrono::seconds(180))
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  std::this_thread::sleep_for(std::chrono::seconds(1));        // the children past their start-up
  const int before = processes_mentioning(d, ::getpid()) - 1;  // not the run itself
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (before < 5) {
    ::kill(-pid, SIGKILL);
    FAIL() << "the run's children did not all start within 180 s (" << before << " running); see " << d << "/log.txt";
  }
  const auto t1 = std::chrono::steady_clock::now();
  int left = processes_mentioning(d, ::getpid());
  while (left > 0 && std::chrono::steady_clock::now() - t1 < std::chrono::seconds(60)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    left = processes_mentioning(d, ::getpid());
  }
  ::kill(-pid, SIGKILL);  // whatever survived (only if the test fails): the run's process group
  EXPECT_EQ(left, 0) << before << " processes of the run were running; " << left
                     << " still ran 60 s after `mcil run` was SIGKILLed; see " << d << "/log.txt";
  if (left == 0) fs::remove_all(dir);
}

// annotations written while the collection was incomplete (here: with one of the two shards not
// yet there) cover only part of the play; `mcil run`, after collect has found every shard whole,
// must annotate anew rather than train the rest of the play without language.
TEST(Run, AnnotationsOfAnIncompleteCollectionAreRedone) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_run_partial_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "aside");
  const std::string d = dir.string();
  const std::string collect = std::string(MCIL_BINARY_DIR "/mcil collect --out ") + d +
                              "/play --set collect.hours=0.01 --set collect.actors=2 > " + d + "/collect.txt 2>&1";
  ASSERT_EQ(std::system(collect.c_str()), 0) << "see " << d << "/collect.txt";
  std::vector<fs::path> shards;
  for (const auto& e : fs::directory_iterator(d + "/play"))
    if (e.path().extension() == ".shard") shards.push_back(e.path());
  ASSERT_GE(shards.size(), 2u);
  // annotate the play as it was part-way: every shard but one
  fs::rename(shards.back(), dir / "aside" / shards.back().filename());
  const std::string annotate = std::string(MCIL_BINARY_DIR "/mcil annotate --play ") + d + "/play --out " + d +
                               "/ann.bin > " + d + "/annotate.txt 2>&1";
  ASSERT_EQ(std::system(annotate.c_str()), 0) << "see " << d << "/annotate.txt";
  fs::rename(dir / "aside" / shards.back().filename(), shards.back());
  ASSERT_EQ(mcil::replay::read_annotations(d + "/ann.bin").shards_size(), int(shards.size()) - 1);

  std::vector<std::string> args = {"--minutes",
                                   "0.05",
                                   "--episodes-per-task",
                                   "1",
                                   "--dir",
                                   d + "/run",
                                   "--in-process",
                                   "--live-evaluators",
                                   "0",
                                   "--dashboard",
                                   "off",
                                   "--set",
                                   "collect.hours=0.01",
                                   "--set",
                                   "collect.actors=2",
                                   "--set",
                                   "replay.play_dir=" + d + "/play",
                                   "--set",
                                   "replay.annotations=" + d + "/ann.bin"};
  for (const auto& e : endpoint_sets(d)) args.push_back(e);
  const std::string log = d + "/log.txt";
  const pid_t pid = spawn_run(args, log);
  ASSERT_GT(pid, 0);
  // once the learner is started the data are settled; the run is not needed further
  const auto t0 = std::chrono::steady_clock::now();
  int status = 0;
  bool exited = false;
  while (slurp(log).find(" learn --") == std::string::npos &&
         std::chrono::steady_clock::now() - t0 < std::chrono::seconds(180)) {
    if (::waitpid(pid, &status, WNOHANG) == pid) {
      exited = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ::kill(-pid, SIGKILL);
  if (!exited) ::waitpid(pid, &status, 0);
  const std::string text = slurp(log);
  ASSERT_NE(text.find(" learn --"), std::string::npos) << "the run did not reach training:\n" << text;
  EXPECT_NE(text.find("annotated while the collection was incomplete"), std::string::npos) << text;
  EXPECT_EQ(text.find("using the annotations in"), std::string::npos) << "the partial annotations were reused:\n"
                                                                      << text;
  EXPECT_TRUE(fs::exists(d + "/ann.bin.partial-play")) << "the old file is kept aside";
  EXPECT_EQ(mcil::replay::read_annotations(d + "/ann.bin").shards_size(), int(shards.size()))
      << "the annotations cover the whole play";
  fs::remove_all(dir);
}

// the lines of `log` where `mcil run` started a child `mcil <command>` ("run: <mcil binary>
// <command> ...", deploy/run.cc spawn_logged).
std::vector<std::string> child_lines(const std::string& log, const std::string& command) {
  const std::string exe = fs::canonical(MCIL_BINARY_DIR "/mcil").string() + " ";
  std::vector<std::string> v;
  std::istringstream in(log);
  for (std::string line; std::getline(in, line);)
    if (line.find("run: " + exe + command + " ") != std::string::npos) v.push_back(line);
  return v;
}

int shard_files(const std::string& dir) {
  int n = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) n += e.path().extension() == ".shard";
  return n;
}

// `mcil run --config C` of a method config on a tiny budget in a temp directory (2 demos per
// task, 0.01 h of play, 6 s of training, one Multi-18 episode per task); its log in <d>/log.txt.
int run_method_config(const std::string& config, const std::string& d) {
  const std::string cmd = std::string(MCIL_BINARY_DIR "/mcil run --config ") + config +
                          " --minutes 0.1 --episodes-per-task 1 --live-evaluators 0 --dashboard off"
                          " --set collect.hours=0.01 --set collect.demos_per_task=2 --set replay.play_dir=" +
                          d + "/play --set replay.annotations=" + d + "/ann.bin --set replay.demo_dir=" + d +
                          "/demos --dir " + d + "/run" + joined(endpoint_sets(d)) + " > " + d + "/log.txt 2>&1";
  return std::system(cmd.c_str());
}

// the final evaluation's results: one line per Multi-18 episode, each of `method`.
void expect_results_of_method(const std::string& d, const std::string& method) {
  std::ifstream in(d + "/run/results.jsonl");
  int lines = 0, of_method = 0;
  for (std::string l; std::getline(in, l);) {
    if (l.empty()) continue;
    ++lines;
    of_method += l.find("\"method\":\"" + method + "\"") != std::string::npos;
  }
  EXPECT_EQ(lines, 18) << d << "/run/results.jsonl";
  EXPECT_EQ(of_method, lines) << "every episode evaluated with --method " << method;
}

// LangBC (configs/langbc.pbtxt) trains on demonstrations alone: the run collects them into
// replay.demo_dir (collect --mode demos, whatever the play settings), collects no play and
// annotates nothing, trains on them (the learner and loaders get no --play/--annotations) and
// evaluates with instructions (method lang). It used to refuse the config (collect.mode demos).
TEST(Run, LangBcCollectsDemonstrationsOnlyTrainsAndEvaluatesWithLanguage) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_run_langbc_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string d = dir.string();
  ASSERT_EQ(run_method_config("langbc", d), 0) << "see " << d << "/log.txt";
  const std::string text = slurp(d + "/log.txt");
  EXPECT_EQ(shard_files(d + "/demos"), 18) << "a shard of demonstrations per task";
  EXPECT_FALSE(fs::exists(d + "/play")) << "no play collected";
  EXPECT_FALSE(fs::exists(d + "/ann.bin")) << "nothing annotated";
  const auto collects = child_lines(text, "collect");
  ASSERT_EQ(collects.size(), 1u) << text;
  EXPECT_NE(collects[0].find("--out " + d + "/demos --mode demos"), std::string::npos) << collects[0];
  EXPECT_TRUE(child_lines(text, "annotate").empty()) << text;
  const auto learns = child_lines(text, "learn"), loaders = child_lines(text, "loader");
  ASSERT_EQ(learns.size(), 1u) << text;
  EXPECT_FALSE(loaders.empty()) << text;
  for (const auto& line : learns)
    EXPECT_TRUE(line.find(" --play ") == std::string::npos && line.find(" --annotations ") == std::string::npos)
        << line;
  for (const auto& line : loaders)
    EXPECT_TRUE(line.find(" --play ") == std::string::npos && line.find(" --annotations ") == std::string::npos)
        << line;
  EXPECT_NE(text.find("demo_lang (lang_scratch, "), std::string::npos) << "the learner's datasets line:\n" << text;
  const std::vector<int64_t> steps = checkpoint_steps(d + "/run/ckpt");
  ASSERT_FALSE(steps.empty()) << "no checkpoint in " << d << "/run/ckpt";
  EXPECT_GT(steps.back(), 0);
  expect_results_of_method(d, "lang");
  fs::remove_all(dir);
}

// Restricted LangLfP (configs/restricted.pbtxt): relabeled play subsampled to as many frames as
// the demonstrations hold, plus the play's language windows. The run collects play and
// demonstrations each into its own directory, annotates the play, trains (the restricted
// subsample sized by the demos) and evaluates with instructions.
TEST(Run, RestrictedCollectsPlayAndDemonstrationsAnnotatesTrainsAndEvaluates) {
  const fs::path dir = fs::temp_directory_path() / ("mcil_run_restricted_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string d = dir.string();
  ASSERT_EQ(run_method_config("restricted", d), 0) << "see " << d << "/log.txt";
  const std::string text = slurp(d + "/log.txt");
  EXPECT_GT(shard_files(d + "/play"), 0);
  EXPECT_EQ(shard_files(d + "/demos"), 18) << "a shard of demonstrations per task";
  EXPECT_TRUE(fs::exists(d + "/ann.bin"));
  const auto collects = child_lines(text, "collect");
  ASSERT_EQ(collects.size(), 2u) << text;
  EXPECT_NE(collects[0].find("--out " + d + "/play --mode play"), std::string::npos) << collects[0];
  EXPECT_NE(collects[1].find("--out " + d + "/demos --mode demos"), std::string::npos) << collects[1];
  EXPECT_EQ(child_lines(text, "annotate").size(), 1u) << text;
  const auto learns = child_lines(text, "learn");
  ASSERT_EQ(learns.size(), 1u) << text;
  EXPECT_NE(learns[0].find(" --play " + d + "/play"), std::string::npos) << learns[0];
  EXPECT_NE(learns[0].find(" --annotations " + d + "/ann.bin"), std::string::npos) << learns[0];
  EXPECT_NE(text.find("dataset restricted_play: restricted play, "), std::string::npos)
      << "the play subsample sized by the demos:\n"
      << text;
  const std::vector<int64_t> steps = checkpoint_steps(d + "/run/ckpt");
  ASSERT_FALSE(steps.empty()) << "no checkpoint in " << d << "/run/ckpt";
  EXPECT_GT(steps.back(), 0);
  expect_results_of_method(d, "lang");
  fs::remove_all(dir);
}

// each refused with exit 1 and its reason (a crash by a signal would read as 128 + it).
TEST(Run, BadFlagsAreRefused) {
  const std::pair<const char*, const char*> cases[] = {{"run --minutes -1", "--minutes must be positive"},
                                                       {"run --ranks 0", "--ranks must be in 1..64"},
                                                       {"run --set model.nope=1", "model.nope"}};
  for (const auto& [args, reason] : cases) {
    const auto r = mcil::testing::run_mcil(args);
    EXPECT_EQ(r.rc, 1) << args << ": " << r.out;
    EXPECT_NE(r.out.find(reason), std::string::npos) << args << ": " << r.out;
  }
}

}  // namespace
