// `mcil eval` and `mcil results` end to end through the binary: the scripted oracle over two
// evaluators, the results file and table, and a damaged checkpoint's error; a full disk (a
// results write error, a torn last line) and an old results file kept until the run ends; a dead
// evaluator's lost episode (exit 3, the lost line and record);
// `mcil results --png` running evaluator/plots.py (and its errors without Python or the script).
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
#include <vector>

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

// can the Python mcil was built with (CMake's MCIL_PYTHON) draw with matplotlib?
bool have_matplotlib() {
  return mcil::testing::run_shell(std::string(MCIL_TEST_PYTHON) + " -c 'import matplotlib'").rc == 0;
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
  // the table, and the chart drawn by evaluator/plots.py (without matplotlib: an error saying so).
  const std::string png = tmp("chart.png");
  std::filesystem::remove(png);
  const CmdOut t = run("results " + res + " --png " + png);
  EXPECT_NE(t.out.find("open_drawer"), std::string::npos) << t.out;
  if (have_matplotlib()) {
    ASSERT_EQ(t.rc, 0) << t.out;
    EXPECT_NE(t.out.find("wrote " + png), std::string::npos) << t.out;
    const std::string bytes = mcil::read_file(png);
    ASSERT_GT(bytes.size(), 24u);
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  } else {
    EXPECT_EQ(t.rc, 1) << t.out;
    EXPECT_NE(t.out.find("matplotlib"), std::string::npos) << t.out;
    EXPECT_FALSE(std::filesystem::exists(png));
  }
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
std::string result_line(int episode, int64_t param_step = 0, const std::string& method = "scripted") {
  mcil::eval::EpisodeRecord r;
  r.param_step = param_step;
  r.method = method;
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

// `mcil results --png` runs $MCIL_PYTHON (default: CMake's MCIL_PYTHON) on $MCIL_PLOTS (default:
// evaluator/plots.py of the source tree): a stand-in shell script shows the exact arguments (one
// run per checkpoint, named by its step, or by its index when steps repeat; the PNG as --out=PATH,
// so one starting with '-' is no option) and that its failure is mcil's; a bare MCIL_PYTHON is
// looked up on $PATH; a Python or a script that is not there is an error naming it, after the
// table, with no PNG written.
TEST(ResultsCli, PngRunsThePlotScriptAndReportsWhatIsMissing) {
  namespace fs = std::filesystem;
  const std::string res = tmp("png.jsonl"), png = tmp("png.png"), stub = tmp("plots_stub.sh");
  mcil::write_file_atomic(res, result_line(0) + "\n" + result_line(1) + "\n");
  const std::string mcil_bin = std::string(MCIL_BINARY_DIR) + "/mcil";
  const std::string bin = mcil_bin + " results " + res + " --png " + png;
  mcil::write_file_atomic(stub, "echo \"stub args: $*\"\nexit 3\n");
  CmdOut r = mcil::testing::run_shell("MCIL_PYTHON=/bin/sh MCIL_PLOTS=" + stub + " " + bin);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("stub args: tasks --out=" + png + " -- " + res + "\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("failed (exit status 3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("no chart written to " + png), std::string::npos) << r.out;

  // MCIL_PYTHON=sh: a name without a slash is looked up on $PATH (posix_spawnp)
  mcil::write_file_atomic(stub, "echo \"stub args: $*\"\n");
  r = mcil::testing::run_shell("MCIL_PYTHON=sh MCIL_PLOTS=" + stub + " " + bin);
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("stub args: tasks --out=" + png + " -- " + res + "\n"), std::string::npos) << r.out;
  r = mcil::testing::run_shell("MCIL_PYTHON=no-such-python-here MCIL_PLOTS=" + stub + " " + bin);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("no-such-python-here cannot be run (not found on $PATH)"), std::string::npos) << r.out;

  // a PNG path starting with '-' reaches the script as the value of --out=
  r = mcil::testing::run_shell("cd " + fs::path(res).parent_path().string() + " && MCIL_PYTHON=/bin/sh MCIL_PLOTS=" +
                               stub + " " + mcil_bin + " results " + res + " --png -dash.png");
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("stub args: tasks --out=-dash.png -- " + res + "\n"), std::string::npos) << r.out;

  // two parameter versions: one chart each, <png without .png>-step<S>.png, each picked by its
  // index in the file, its step and its method (plots.py refuses a pick that does not agree).
  const std::string steps = tmp("steps.jsonl");
  mcil::write_file_atomic(steps, result_line(0, 0) + "\n" + result_line(1, 5) + "\n");
  r = mcil::testing::run_shell("MCIL_PYTHON=/bin/sh MCIL_PLOTS=" + stub + " " + mcil_bin + " results " + steps +
                               " --png " + tmp("v.png"));
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("stub args: tasks --out=" + tmp("v-step0.png") + " --version=0 --step=0 --method=scripted -- " +
                       steps + "\n"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("stub args: tasks --out=" + tmp("v-step5.png") + " --version=1 --step=5 --method=scripted -- " +
                       steps + "\n"),
            std::string::npos)
      << r.out;
  // two checkpoints at one step (an --append of --method scripted and an untrained checkpoint):
  // named by their index in the file, <png without .png>-<I>.png
  const std::string same = tmp("same_step.jsonl");
  mcil::write_file_atomic(same, result_line(0, 0) + "\n" + result_line(1, 0, "lang") + "\n");
  r = mcil::testing::run_shell("MCIL_PYTHON=/bin/sh MCIL_PLOTS=" + stub + " " + mcil_bin + " results " + same +
                               " --png " + tmp("same.png"));
  EXPECT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("stub args: tasks --out=" + tmp("same-0.png") + " --version=0 --step=0 --method=scripted -- " +
                       same + "\n"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("stub args: tasks --out=" + tmp("same-1.png") + " --version=1 --step=0 --method=lang -- " +
                       same + "\n"),
            std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("-step0.png"), std::string::npos) << r.out;

  fs::remove(png);
  r = mcil::testing::run_shell("MCIL_PYTHON=/nonexistent/python3 " + bin);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("open_drawer"), std::string::npos) << r.out;  // the table comes first
  EXPECT_NE(r.out.find("/nonexistent/python3 cannot be run"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("python3-matplotlib"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("MCIL_PYTHON"), std::string::npos) << r.out;
  r = mcil::testing::run_shell("MCIL_PLOTS=/nonexistent/plots.py " + bin);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("MCIL_PLOTS=/nonexistent/plots.py: No such file or directory"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(png));
}

// `mcil results /dev/stdin --png F`: a pipe is read once, so the script gets a temporary copy of
// what mcil read (labelled with the name given), removed when mcil is done; the table is the same.
TEST(ResultsCli, PngOfPipedResultsGoesThroughATemporaryCopy) {
  namespace fs = std::filesystem;
  const std::string res = tmp("piped.jsonl"), png = tmp("piped.png"), stub = tmp("plots_cat_stub.sh");
  const std::string lines = result_line(0) + "\n" + result_line(1) + "\n";
  mcil::write_file_atomic(res, lines);
  // prints its arguments, then the file it was given (the input after "--", less its ":LABEL")
  mcil::write_file_atomic(stub,
                          "echo \"stub args: $*\"\nfor a in \"$@\"; do last=$a; done\n"
                          "echo \"stub reads: ${last%:*}\"\ncat \"${last%:*}\"\n");
  const CmdOut r = mcil::testing::run_shell("cat " + res + " | MCIL_PYTHON=/bin/sh MCIL_PLOTS=" + stub + " " +
                                            std::string(MCIL_BINARY_DIR) + "/mcil results /dev/stdin --png " + png);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("open_drawer"), std::string::npos) << r.out;  // the table of what was piped
  EXPECT_NE(r.out.find("stub args: tasks --out=" + png + " -- "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(":stdin\n"), std::string::npos) << r.out;  // the label: the name given
  EXPECT_NE(r.out.find(lines), std::string::npos) << "the copy holds what was piped:\n" << r.out;
  const size_t at = r.out.find("stub reads: ");
  ASSERT_NE(at, std::string::npos) << r.out;
  const std::string copy = r.out.substr(at + 12, r.out.find('\n', at) - at - 12);
  EXPECT_NE(copy, "/dev/stdin") << r.out;
  EXPECT_NE(copy.find("mcil-results-"), std::string::npos) << copy;
  EXPECT_FALSE(fs::exists(copy)) << copy << " is left behind";
  // the same through a failing script: the copy is removed too
  mcil::write_file_atomic(stub, "for a in \"$@\"; do last=$a; done\necho \"stub reads: ${last%:*}\"\nexit 4\n");
  const CmdOut f = mcil::testing::run_shell("cat " + res + " | MCIL_PYTHON=/bin/sh MCIL_PLOTS=" + stub + " " +
                                            std::string(MCIL_BINARY_DIR) + "/mcil results /dev/stdin --png " + png);
  EXPECT_EQ(f.rc, 1) << f.out;
  const size_t at2 = f.out.find("stub reads: ");
  ASSERT_NE(at2, std::string::npos) << f.out;
  const std::string copy2 = f.out.substr(at2 + 12, f.out.find('\n', at2) - at2 - 12);
  EXPECT_FALSE(fs::exists(copy2)) << copy2 << " is left behind after a failure";
}

// /dev/full fails every write with ENOSPC, as a full disk does: the run stops and exits non-zero
// naming the file (the results writer used to ignore write errors and exit 0).
TEST(EvalCli, AResultsWriteErrorIsReportedNamingTheFile) {
  const CmdOut r =
      run("eval --method scripted --evaluators 1 --episodes-per-task 1 --tasks open_drawer,push_red "
          "--results /dev/full");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("cannot write the results file /dev/full: No space left on device"), std::string::npos) << r.out;
}

// a dead evaluator loses only its in-flight episode: MCIL_EVAL_TEST_DIE_AT_EPISODE=1 SIGKILLs
// evaluator 1 as it starts episode 1, before it finished any, so a replacement runs its 3 and 5;
// the run exits 3 with one lost line, its summary counts the loss and `mcil results` reports it.
// Mutations caught: lost episodes not written, the death not counted, exit 0 after a death, no
// replacement forked (3 and 5 lost too), the lost episode rerun.
TEST(EvalCli, ADeadEvaluatorLosesOnlyItsInFlightEpisode) {
  const std::string res = tmp("died.jsonl");
  const CmdOut r = mcil::testing::run_shell(
      "MCIL_EVAL_TEST_DIE_AT_EPISODE=1 " + std::string(MCIL_BINARY_DIR) +
      "/mcil eval --method scripted --evaluators 2 --episodes-per-task 3 --tasks open_drawer,push_red --results " +
      res);
  EXPECT_EQ(r.rc, 3) << r.out;
  EXPECT_NE(r.out.find("killed by signal 9; lost episode 1, 2 to reassign"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("5 episodes in "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(" over 2 evaluators; 1 lost, 1 evaluator deaths\n"), std::string::npos) << r.out;
  const auto recs = mcil::eval::read_results(res);
  ASSERT_EQ(recs.size(), 6u) << mcil::read_file(res);
  std::vector<int> lost;
  std::set<int> ran;
  for (const auto& e : recs) {
    if (e.lost) {
      lost.push_back(e.episode);
      continue;
    }
    EXPECT_TRUE(ran.insert(e.episode).second) << "episode " << e.episode << " twice";
    EXPECT_EQ(e.evaluator, e.episode % 2);  // the replacement keeps its evaluator's index
  }
  EXPECT_EQ(lost, std::vector<int>{1});
  EXPECT_EQ(ran, (std::set<int>{0, 2, 3, 4, 5}));
  const CmdOut t = run("results " + res);
  EXPECT_EQ(t.rc, 0) << t.out;
  EXPECT_NE(t.out.find("lost episodes: 1 (evaluator died while running them)\n"), std::string::npos) << t.out;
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
