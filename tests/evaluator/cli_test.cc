// `mcil eval` and `mcil results` end to end through the binary: the scripted oracle over two
// evaluators, the results file and table, and a damaged checkpoint's error; a full disk (a
// results write error, a torn last line) and an old results file kept until the run ends.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <set>
#include <sstream>
#include <thread>

#include "common/atomic_file.h"
#include "evaluator/results.h"
#include "tests/common/run_mcil.h"

namespace {

using mcil::testing::CmdOut;
CmdOut run(const std::string& args) { return mcil::testing::run_mcil(args); }

std::string tmp(const std::string& name) {
  auto dir = std::filesystem::temp_directory_path() / ("mcil_eval_cli_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

TEST(EvalCli, ScriptedTwoEvaluatorsWritesResultsAndTable) {
  const std::string res = tmp("scripted.jsonl");
  const CmdOut r =
      run("eval --method scripted --evaluators 2 --episodes-per-task 3 --tasks open_drawer,push_red,close_sliding "
          "--chains 2 --chain-samples 4 --results " +
          res);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("Multi-18"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Chain-2"), std::string::npos) << r.out;
  const auto recs = mcil::eval::read_results(res);
  ASSERT_EQ(recs.size(), 9u + 4u);
  std::set<int> episodes, evaluators;
  int ok = 0;
  for (const auto& e : recs) {
    EXPECT_TRUE(episodes.insert(e.episode).second) << "episode " << e.episode << " twice";
    evaluators.insert(e.evaluator);
    EXPECT_EQ(e.evaluator, e.episode % 2);
    EXPECT_EQ(e.method, "scripted");
    for (bool b : e.success) ok += b;
  }
  EXPECT_EQ(evaluators.size(), 2u);
  EXPECT_GE(ok, 15);  // of 9 + 8 stages
  const std::string png = tmp("chart.png");
  const CmdOut t = run("results " + res + " --png " + png);
  ASSERT_EQ(t.rc, 0) << t.out;
  EXPECT_NE(t.out.find("open_drawer"), std::string::npos) << t.out;
  EXPECT_TRUE(std::filesystem::exists(png));
  // the standard table of the same file: its rows, the eval seed's column, the chain protocol.
  const CmdOut st = run("results " + res + " --standard");
  ASSERT_EQ(st.rc, 0) << st.out;
  EXPECT_NE(st.out.find("| row | seed 100 | all | 95% interval |"), std::string::npos) << st.out;
  EXPECT_NE(st.out.find("| Multi-18 (test) |"), std::string::npos) << st.out;
  EXPECT_NE(st.out.find("| Chain-2, 4 sequences |"), std::string::npos) << st.out;
  for (const auto& e : recs) {
    if (e.kind == mcil::eval::EpisodeKind::kChain) {
      EXPECT_EQ(e.chain_protocol, "paper");
    }
  }
}

TEST(EvalCli, BadInputsGiveClearErrors) {
  const std::string bad = tmp("bad.ckpt");
  mcil::write_file_atomic(bad, "MCILCKPT garbage");
  CmdOut r = run("eval --checkpoint " + bad + " --episodes-per-task 1 --results " + tmp("x.jsonl"));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.out.find(bad), std::string::npos) << r.out;
  r = run("eval --method scripted --chains 7 --results " + tmp("y.jsonl"));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.out.find("--chains"), std::string::npos) << r.out;
  r = run("eval --method flying --checkpoint " + bad);
  EXPECT_NE(r.rc, 0);
  r = run("eval --method scripted --benchmark standard --chains 2 --results " + tmp("z.jsonl"));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.out.find("drop --chains"), std::string::npos) << r.out;
  r = run("eval --method scripted --benchmark fancy --results " + tmp("z.jsonl"));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.out.find("'standard'"), std::string::npos) << r.out;
  r = run("eval --method scripted --benchmark standard --set eval.chain_protocol=continue --results " + tmp("z.jsonl"));
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.out.find("paper's protocol"), std::string::npos) << r.out;
  const std::string junk = tmp("junk.jsonl");
  mcil::write_file_atomic(junk, "{\"format\":1}\n");
  r = run("results " + junk);
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.out.find(junk + ":1"), std::string::npos) << r.out;
}

// one results line of a Multi-18 episode.
std::string result_line(int episode) {
  mcil::eval::EpisodeRecord r;
  r.method = "scripted";
  r.kind = mcil::eval::EpisodeKind::kMulti;
  r.tasks = {"open_drawer"};
  r.instructions = {"open the drawer"};
  r.success = {true};
  r.valid = {true};
  r.steps = {100};
  r.episode = episode;
  return mcil::eval::record_to_json(r);
}

// a results file whose last line was cut short (a full disk): the table of the whole lines and a
// warning naming the file and line (the whole file used to be refused); a bad line in the middle
// is still an error naming it.
TEST(ResultsCli, ATornLastLineIsSkippedWithAWarning) {
  const std::string res = tmp("torn.jsonl");
  const std::string a = result_line(0), b = result_line(1);
  mcil::write_file_atomic(res, a + "\n" + b + "\n" + b.substr(0, b.size() / 2));
  CmdOut r = run("results " + res);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("torn last line"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(res + ":3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("2/2"), std::string::npos) << r.out;  // open_drawer 2/2
  mcil::write_file_atomic(res, a + "\n" + b.substr(0, b.size() / 2) + "\n" + b + "\n");
  r = run("results " + res);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find(res + ":2"), std::string::npos) << r.out;
}

// /dev/full fails every write with ENOSPC, as a full disk does: the run stops and exits non-zero
// naming the file (the results writer used to ignore write errors and exit 0).
TEST(EvalCli, AResultsWriteErrorIsReportedNamingTheFile) {
  const CmdOut r = run("eval --method scripted --evaluators 1 --episodes-per-task 1 --tasks open_drawer,push_red "
                       "--results /dev/full");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("cannot write the results file /dev/full: No space left on device"), std::string::npos)
      << r.out;
}

// `mcil eval` writes its results through a temporary file renamed over the results file at the
// end: a run killed part-way leaves the old file as it was (it used to empty it at the start).
TEST(EvalCli, AnExistingResultsFileIsKeptUntilTheRunEnds) {
  namespace fs = std::filesystem;
  const std::string res = tmp("kept.jsonl"), log = tmp("kept.log");
  const std::string old = result_line(0) + "\n" + result_line(1) + "\n";
  mcil::write_file_atomic(res, old);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string c = "exec " + std::string(MCIL_BINARY_DIR) +
                          "/mcil eval --method scripted --evaluators 1 --episodes-per-task 20 --results " + res +
                          " > " + log + " 2>&1";
    ::execl("/bin/sh", "sh", "-c", c.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // until the run writes its first results: its temporary file appears (or, as it used to, the
  // results file is emptied)
  const std::string tmp_file = res + ".tmp." + std::to_string(pid);  // exec: the shell's pid is mcil's
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (!fs::exists(tmp_file) && mcil::read_file(res) == old && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const bool started = fs::exists(tmp_file);
  ::kill(pid, SIGKILL);
  int status = 0;
  ::waitpid(pid, &status, 0);
  EXPECT_TRUE(started) << "no temporary file " << tmp_file << "; " << mcil::read_file(log);
  EXPECT_TRUE(WIFSIGNALED(status)) << "the run ended before it was killed: " << mcil::read_file(log);
  EXPECT_EQ(mcil::read_file(res), old) << "the old results file was changed before the run ended";
  fs::remove(tmp_file);
}

// `mcil overfit` on a tiny collected play set and a small model: the loss on the one fixed batch
// falls, the bin-error report is printed, --dump writes the batch in its documented layout, and
// bad flags are refused.
TEST(OverfitCli, FitsOneFixedBatchAndDumpsIt) {
  const std::string play = tmp("overfit_play");
  CmdOut r = run("collect --out " + play + " --hours 0.02 --actors 1 --seed 5");
  ASSERT_EQ(r.rc, 0) << r.out;
  const std::string small = " --set model.mlp_hidden=32 --set model.rnn_hidden=32 --set model.plan_dim=8";
  r = run("overfit --play " + play + " --windows 4 --steps 200 --print-every 199 --threads 1" + small);
  ASSERT_EQ(r.rc, 0) << r.out;
  // rows "step loss nll kl grad_norm ...": the first (step 1) and the last (step 200)
  std::istringstream in(r.out);
  std::string line;
  double first = -1, last = -1;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    long step;
    double loss;
    if (ls >> step >> loss) {
      if (step == 1) first = loss;
      if (step == 200) last = loss;
    }
  }
  ASSERT_GT(first, 0) << r.out;
  ASSERT_GT(last, 0) << r.out;
  EXPECT_LT(last, first - 5.0) << r.out;
  EXPECT_NE(r.out.find("mean |bin error| of the mode action"), std::string::npos) << r.out;

  const std::string dump = tmp("batch.bin");
  r = run("overfit --play " + play + " --windows 3 --dump " + dump + small);
  ASSERT_EQ(r.rc, 0) << r.out;
  FILE* f = std::fopen(dump.c_str(), "rb");
  ASSERT_NE(f, nullptr);
  int32_t bt[2] = {0, 0};
  ASSERT_EQ(std::fread(bt, 4, 2, f), 2u);
  std::fclose(f);
  EXPECT_EQ(bt[0], 3);
  EXPECT_EQ(bt[1], 32);  // cpu's train.window_max
  const size_t B = size_t(bt[0]), T = size_t(bt[1]);
  EXPECT_EQ(std::filesystem::file_size(dump), 8 + 4 * (B * T * 19 + B * T * 8 + B + B * 19));

  r = run("overfit --play " + play + " --windows 0");
  EXPECT_NE(r.rc, 0);
  EXPECT_NE(r.out.find("--windows"), std::string::npos) << r.out;
  r = run("overfit --play " + play + " --set model.obs=pixels");
  EXPECT_NE(r.rc, 0);
}

}  // namespace
