// the learner end to end on a tiny collected play set: batches from the shards, 2 ranks vs 1
// rank with the full batch, replicas identical, checkpoints (SIGKILL + resume gives the same
// parameters as an uninterrupted run, damaged checkpoints skipped, SIGTERM checkpoints and
// exits, a resume with a changed config refused naming the field), NaN stops with a message, a
// metrics file that cannot be written (a full disk) stops the run naming it.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "learner/checkpoints.h"
#include "model/model.h"
#include "proto/config.h"
#include "replay/batch_builder.h"
#include "replay/shard.h"
#include "sim/env.h"
#include "tests/common/processes.h"

namespace fs = std::filesystem;
using namespace mcil;

namespace {

const std::string kMcil = MCIL_BINARY_DIR "/mcil";
const std::string kMpi =
    "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 mpirun "
    "--oversubscribe ";

std::string slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// runs a shell command, output (stdout + stderr) into *out; returns the exit status.
int sh(const std::string& cmd, std::string* out = nullptr) {
  const std::string log =
      (fs::temp_directory_path() / ("mcil-learner-test-" + std::to_string(getpid()) + ".log")).string();
  const int rc = std::system((cmd + " > " + log + " 2>&1").c_str());
  if (out) *out = slurp(log);
  fs::remove(log);
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128 + (WIFSIGNALED(rc) ? WTERMSIG(rc) : 0);
}

// a tiny play set and annotation file, made once for the whole suite.
class Learner : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("mcil-learner-" + std::to_string(getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
    std::string out;
    ASSERT_EQ(sh(kMcil + " collect --out " + play() + " --hours 0.01 --actors 1 --seed 3", &out), 0) << out;
    ASSERT_EQ(sh(kMcil + " annotate --play " + play() + " --out " + ann() + " --count 40", &out), 0) << out;
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static std::string play() { return (root_ / "play").string(); }
  static std::string ann() { return (root_ / "ann.bin").string(); }
  static std::string dir(const std::string& name) { return (root_ / name).string(); }
  // the tiny model every run here trains
  static std::vector<std::string> sets() {
    return {"model.mlp_hidden=32", "model.rnn_hidden=32", "train.batch_sequences=4"};
  }
  static std::string learn(const std::string& ckdir, int steps, const std::string& extra = "") {
    std::string c = kMcil + " learn --play " + play() + " --annotations " + ann() + " --checkpoint-dir " + ckdir +
                    " --steps " + std::to_string(steps) + " --checkpoint-every 10 --log-every 5 --threads 1";
    for (const auto& s : sets()) c += " --set " + s;
    return c + " " + extra;
  }
  static proto::Config config() {
    proto::Config cfg = load_config("cpu", sets());
    cfg.mutable_replay()->set_play_dir(play());
    cfg.mutable_replay()->set_annotations(ann());
    return cfg;
  }
  struct Loaded {
    std::vector<float> values, m, v;
    int64_t step = 0;
  };
  static Loaded load(const std::string& path) {
    const proto::Config cfg = config();
    model::Model m(model::dims_from_config(cfg), 1);
    nn::Adam adam(m.params().size());
    Loaded l;
    l.step = nn::load_checkpoint(path, m.params(), &adam).step;
    l.values.assign(m.params().value(), m.params().value() + m.params().size());
    l.m.assign(adam.m(), adam.m() + adam.size());
    l.v.assign(adam.v(), adam.v() + adam.size());
    return l;
  }
  static fs::path root_;
};
fs::path Learner::root_;

TEST_F(Learner, BatchesComeFromTheShardsAndAreSeededPerStepAndStream) {
  const proto::Config cfg = config();
  const lang::Tokenizer tok = replay::training_tokenizer(cfg);
  replay::BatchBuilder a(cfg, &tok, 7, 0), b(cfg, &tok, 7, 0), c(cfg, &tok, 7, 1);
  ASSERT_EQ(a.num_datasets(), 2);
  EXPECT_EQ(a.goal(0), model::GoalKind::kObs);
  EXPECT_EQ(a.goal(1), model::GoalKind::kLangScratch);
  EXPECT_EQ(a.num_windows(1), 40u);
  const model::Model m(model::dims_from_config(cfg), 1);
  const sim::ActionBounds& ab = sim::action_bounds();
  const model::ActionQuantizer q = model::action_quantizer(cfg.model(), ab.lo, ab.hi);
  const replay::ShardSet& set = a.play_shards();
  model::Batch x, y, z;
  for (int k = 0; k < 2; ++k) {
    a.set_step(5), b.set_step(5), c.set_step(5);
    a.build(k, 6, x), b.build(k, 6, y), c.build(k, 6, z);
    EXPECT_NO_THROW(model::check_batch(x, m.batch_shape()));
    EXPECT_EQ(x.B, 6);
    EXPECT_EQ(x.T, cfg.train().window_max());
    EXPECT_EQ(x.states, y.states) << "same seed, stream and step: same batch";
    EXPECT_NE(x.states, z.states) << "another rank (stream) draws other windows";
    for (int i = 0; i < x.B; ++i) {
      EXPECT_GE(x.lengths[i], k == 0 ? cfg.train().window_min() : 2);
      EXPECT_LE(x.lengths[i], cfg.train().window_max());
      if (k == 0)  // goal = last valid state
        for (int j = 0; j < 19; ++j)
          EXPECT_EQ(x.goal_states[i * 19 + j], x.states[(size_t(i) * x.T + x.lengths[i] - 1) * 19 + j]);
      else
        EXPECT_GE(x.token_lengths[i], 1);
    }
    // every window is a run of shard frames model.control_stride (N) apart whose actions (the
    // command on the last frame before the next step) quantize to the batch's bins
    const int N = std::max(1, cfg.model().control_stride());
    int found = 0;
    for (int i = 0; i < x.B; ++i) {
      const float* s0 = &x.states[size_t(i) * x.T * 19];
      for (size_t e = 0; e < set.num_episodes() && !found; ++e) {
        const replay::FrameSpan f = set.frames(e, 0, set.episode(e).frames);
        for (int t = 0; t + N * x.lengths[i] <= f.count; ++t) {
          if (!std::equal(s0, s0 + 19, f.states + size_t(t) * 19)) continue;
          bool ok = true;
          for (int u = 0; u < x.lengths[i] && ok; ++u) {
            const size_t fr = size_t(t) + size_t(N) * u;
            int32_t bins[8];
            q.quantize(f.actions + (fr + N - 1) * 8, f.states + fr * 19, bins);
            ok = std::equal(f.states + fr * 19, f.states + fr * 19 + 19, &x.states[(size_t(i) * x.T + u) * 19]) &&
                 std::equal(bins, bins + 8, &x.actions[(size_t(i) * x.T + u) * 8]);
          }
          found += ok;
          break;
        }
      }
    }
    EXPECT_GT(found, 0);
  }
  a.set_step(6);
  a.build(0, 6, y);
  a.set_step(5);
  a.build(0, 6, z);
  EXPECT_NE(x.states, y.states) << "another step: other windows";
}

// catches: mpirun launching singletons, a skipped allreduce, a gradient wrong in one small tensor.
TEST_F(Learner, TwoRanksWithHalfBatchesMatchOneRankWithTheFullBatch) {
  const std::string step_main = MCIL_BINARY_DIR "/tests/learner/step_main";
  const std::string one = dir("r1"), two = dir("r2");
  std::string out;
  ASSERT_EQ(sh(step_main + " " + one + " 1 3", &out), 0) << out;
  EXPECT_NE(out.find("rank 0/1:"), std::string::npos) << out;
  ASSERT_EQ(sh(kMpi + "-np 2 " + step_main + " " + two + " 2 3", &out), 0) << out;
  EXPECT_NE(out.find("rank 0/2:"), std::string::npos) << out;
  EXPECT_NE(out.find("rank 1/2:"), std::string::npos) << out;
  auto read = [](const std::string& p) {
    const std::string s = slurp(p);
    std::vector<float> r(s.size() / sizeof(float));
    std::memcpy(r.data(), s.data(), r.size() * sizeof(float));
    return r;
  };
  const std::vector<float> g1 = read(one + ".grad"), g2 = read(two + ".grad");
  const std::vector<float> p1 = read(one + ".params"), p2 = read(two + ".params");
  ASSERT_EQ(g1.size(), g2.size());
  ASSERT_GT(g1.size(), 1000u);
  // the tensors of the flat buffer: name offset size frozen, one line each (step_main.cc)
  struct Tensor {
    std::string name;
    size_t offset = 0, size = 0;
    int frozen = 0;
  };
  std::vector<Tensor> tensors;
  {
    std::istringstream in(slurp(one + ".tensors"));
    for (Tensor t; in >> t.name >> t.offset >> t.size >> t.frozen;) tensors.push_back(t);
  }
  ASSERT_GT(tensors.size(), 5u);
  EXPECT_EQ(slurp(one + ".tensors"), slurp(two + ".tensors"));
  double gmax = 0, pdiff = 0;
  for (size_t i = 0; i < g1.size(); ++i) {
    gmax = std::max(gmax, double(std::fabs(g1[i])));
    pdiff = std::max(pdiff, double(std::fabs(p1[i] - p2[i])));
  }
  EXPECT_GT(gmax, 1e-3);
  // per tensor: float summation order differs (two halves vs one batch), so 1e-4 of that
  // tensor's largest entry; one global tolerance would miss a tensor with small gradients
  for (const Tensor& t : tensors) {
    ASSERT_LE(t.offset + t.size, g1.size()) << t.name;
    double tmax = 0, tdiff = 0;
    for (size_t i = t.offset; i < t.offset + t.size; ++i) {
      tmax = std::max(tmax, double(std::fabs(g1[i])));
      tdiff = std::max(tdiff, double(std::fabs(g1[i] - g2[i])));
    }
    if (!t.frozen) {
      EXPECT_GT(tmax, 0.0) << t.name << " has no gradient: the comparison would be empty";
    }
    EXPECT_LE(tdiff, 1e-4 * tmax + 1e-9 * gmax)
        << t.name << ": averaged half-batch gradients differ from the full batch's (max |g1| " << tmax << ")";
  }
  // 3 Adam steps of lr 2e-4: parameters agree far below one step's size
  EXPECT_LT(pdiff, 2e-5);
}

// catches: mpirun launching singletons (each would log "1 rank(s)").
TEST_F(Learner, TwoRanksStayIdenticalAndCheckpoint) {
  std::string out;
  const std::string d = dir("mpi2");
  ASSERT_EQ(sh(kMpi + "-np 2 " + learn(d, 12, "--check-every 1"), &out), 0) << out;
  EXPECT_NE(out.find("2 rank(s)"), std::string::npos) << out;
  const auto ck = learner::list_checkpoints(d);
  ASSERT_FALSE(ck.empty());
  EXPECT_EQ(load(ck.front()).step, 12);
}

// an error on one rank alone (here injected on rank 1 after step 6) ends the whole job with the
// message, within seconds. It used to hang: rank 1 unwound into MPI_Finalize, which waits for
// every rank, while rank 0 waited for rank 1 in the next step's collective.
TEST_F(Learner, AnErrorOnOneRankEndsEveryRankWithItsMessage) {
  std::string out;
  const std::string d = dir("one-rank-fails");
  const int rc =
      sh("timeout -s KILL 60 env MCIL_LEARN_TEST_THROW_AT_STEP=6 " + kMpi + "-np 2 " + learn(d, 100000), &out);
  // mpirun has exited; its ranks, if any are left, get 5 s to go
  std::vector<pid_t> left = mcil::testing::pids_with_arg(d, "learn");
  for (int i = 0; i < 100 && !left.empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    left = mcil::testing::pids_with_arg(d, "learn");
  }
  for (pid_t p : left) kill(p, SIGKILL);
  ASSERT_NE(rc, 137) << "the ranks hung after one failed (killed after 60 s):\n" << out;
  EXPECT_NE(rc, 0) << out;
  EXPECT_TRUE(left.empty()) << left.size() << " rank(s) left running";
  EXPECT_NE(out.find("error on rank 1: test fault after step 6"), std::string::npos) << out;
}

TEST_F(Learner, SigkillThenResumeGivesTheUninterruptedParameters) {
  std::string out;
  const std::string a = dir("straight"), b = dir("killed");
  ASSERT_EQ(sh(learn(a, 30), &out), 0) << out;
  const Loaded ref = load(learner::checkpoint_path(a, 30));
  EXPECT_EQ(ref.step, 30);

  // a slowed-down run, SIGKILLed once its first checkpoint is on disk
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    setenv("MCIL_LEARN_TEST_STEP_DELAY_MS", "100", 1);
    const std::string c = "exec " + learn(b, 30) + " > " + dir("killed.log") + " 2>&1";
    execl("/bin/sh", "sh", "-c", c.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (learner::list_checkpoints(b).empty() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the run ended before it was killed: " << slurp(dir("killed.log"));
  const auto left = learner::list_checkpoints(b);
  ASSERT_EQ(left.size(), 1u) << "killed after its first checkpoint";
  const int64_t at = load(left.front()).step;
  EXPECT_EQ(at, 10);

  ASSERT_EQ(sh(learn(b, 30, "--resume"), &out), 0) << out;
  EXPECT_NE(out.find("at step " + std::to_string(at)), std::string::npos) << out;
  const Loaded res = load(learner::checkpoint_path(b, 30));
  EXPECT_EQ(res.step, 30);
  EXPECT_EQ(res.values, ref.values) << "resumed parameters differ from the uninterrupted run";
  EXPECT_EQ(res.m, ref.m);
  EXPECT_EQ(res.v, ref.v);

  // without --resume an existing checkpoint directory is refused
  EXPECT_EQ(sh(learn(b, 40), &out), 1);
  EXPECT_NE(out.find("--resume"), std::string::npos) << out;

  // the newest checkpoint damaged: resume skips it with a message and redoes the steps from the one before
  const std::string d = dir("damaged");
  fs::copy(a, d);
  {
    const std::string p = learner::checkpoint_path(d, 30);
    std::fstream f(p, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(-100, std::ios::end);
    const char was = char(f.get());
    f.seekp(-100, std::ios::end);
    f.put(char(was ^ 0x5a));  // flip bits (setting a value could leave the byte as it was)
  }
  ASSERT_EQ(sh(learn(d, 30, "--resume"), &out), 0) << out;
  EXPECT_NE(out.find("skipped damaged checkpoint " + learner::checkpoint_path(d, 30)), std::string::npos) << out;
  EXPECT_NE(out.find("at step 20"), std::string::npos) << out;
  EXPECT_EQ(load(learner::checkpoint_path(d, 30)).values, ref.values);
}

// train.ema_decay: the running average of the parameters is in every checkpoint, it does not
// change what is trained, a resumed run continues it exactly, and `mcil eval` acts with it unless
// eval.weights says "trained" (the results name which).
TEST_F(Learner, TheParameterAverageIsCheckpointedAndResumedAndActs) {
  // a constant lr: a 20-step run is then the first 20 steps of a 30-step one
  const std::string constant = "--set train.lr_decay_share=0", ema = constant + " --set train.ema_decay=0.9";
  std::string out;
  const std::string plain = dir("avg-plain"), straight = dir("avg-straight"), resumed = dir("avg-resumed");
  ASSERT_EQ(sh(learn(plain, 20, constant), &out), 0) << out;
  ASSERT_EQ(sh(learn(straight, 30, ema), &out), 0) << out;
  ASSERT_EQ(sh(learn(resumed, 20, ema), &out), 0) << out;
  ASSERT_EQ(sh(learn(resumed, 30, ema + " --resume"), &out), 0) << out;

  const proto::Config cfg = config();
  struct WithAverage {
    std::vector<float> values, average;
  };
  auto load_avg = [&](const std::string& path) {
    model::Model m(model::dims_from_config(cfg), 1);
    WithAverage w;
    nn::load_checkpoint(path, m.params(), nullptr, &w.average);
    w.values.assign(m.params().value(), m.params().value() + m.params().size());
    return w;
  };
  const WithAverage at20 = load_avg(learner::checkpoint_path(straight, 20));
  EXPECT_EQ(at20.values, load(learner::checkpoint_path(plain, 20)).values) << "the average changed the training";
  ASSERT_EQ(at20.average.size(), at20.values.size());
  EXPECT_NE(at20.average, at20.values);
  EXPECT_TRUE(load_avg(learner::checkpoint_path(plain, 20)).average.empty());
  const WithAverage a = load_avg(learner::checkpoint_path(straight, 30)),
                    b = load_avg(learner::checkpoint_path(resumed, 30));
  EXPECT_EQ(b.values, a.values);
  EXPECT_EQ(b.average, a.average) << "the resumed run's average differs from the uninterrupted run's";
  // a run without the average resumed with it on: it starts from the parameters, and says so
  ASSERT_EQ(sh(learn(plain, 30, ema + " --resume"), &out), 0) << out;
  EXPECT_NE(out.find("has no parameter average"), std::string::npos) << out;
  EXPECT_EQ(load_avg(learner::checkpoint_path(plain, 30)).average.size(), a.values.size());

  // one Multi-18 episode each way: the log and the results name the parameters that acted
  const std::string ck = learner::checkpoint_path(straight, 30);
  for (const std::string weights : {"average", "trained"}) {
    const std::string res = dir("avg-" + weights + ".jsonl");
    ASSERT_EQ(
        sh(kMcil + " eval --checkpoint " + ck + " --tasks push_red --episodes-per-task 1 --evaluators 1 --results " +
               res + " --set eval.weights=" + weights,
           &out),
        0)
        << out;
    EXPECT_NE(out.find(weights == "average" ? "averaged parameters" : "trained parameters"), std::string::npos) << out;
    EXPECT_NE(slurp(res).find(ck + " (" + weights + ")"), std::string::npos) << slurp(res);
  }
  EXPECT_EQ(
      sh(kMcil + " eval --checkpoint " + ck + " --tasks push_red --episodes-per-task 1 --set eval.weights=mean", &out),
      1)
      << out;
  EXPECT_NE(out.find("eval.weights"), std::string::npos) << out;
}

TEST_F(Learner, SigtermWritesACheckpointAndExitsCleanly) {
  const std::string d = dir("term");
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    setenv("MCIL_LEARN_TEST_STEP_DELAY_MS", "100", 1);
    const std::string c = "exec " + learn(d, 1000) + " > " + dir("term.log") + " 2>&1";
    execl("/bin/sh", "sh", "-c", c.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  // signalled once the run is past its periodic checkpoint of step 10: the metrics row of step 15
  // (--log-every 5; flushed as it is written) is on disk. This waited 250 ms after the first
  // checkpoint, which a loaded machine could spend before step 11.
  const std::string metrics = d + "/metrics.tsv";
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  int status = 0;
  bool exited = false;
  while (slurp(metrics).find("\n15\t") == std::string::npos && std::chrono::steady_clock::now() < deadline) {
    if (waitpid(pid, &status, WNOHANG) == pid) {
      exited = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (exited || slurp(metrics).find("\n15\t") == std::string::npos) {
    if (!exited) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
    }
    FAIL() << "the run did not reach step 15 (exited early: " << exited << "); log:\n" << slurp(dir("term.log"));
  }
  kill(pid, SIGTERM);
  waitpid(pid, &status, 0);
  const std::string log = slurp(dir("term.log"));
  ASSERT_TRUE(WIFEXITED(status)) << log;
  EXPECT_EQ(WEXITSTATUS(status), 0) << log;
  EXPECT_NE(log.find("stop signal"), std::string::npos) << log;
  const auto ck = learner::list_checkpoints(d);
  ASSERT_FALSE(ck.empty());
  const int64_t step = load(ck.front()).step;
  EXPECT_GE(step, 15) << "the stop checkpoint is of the step the signal came at, after step 15";
  EXPECT_GT(step, 10) << "the stop checkpoint is newer than the periodic one";
  EXPECT_LT(step, 1000);
  EXPECT_NE(log.find("final checkpoint: " + ck.front()), std::string::npos) << log;
}

// train.minutes stops the run long before train.steps: the learner sees it coming and ends the
// learning-rate decay there (metrics.tsv's lr column: train.lr first, near train.lr_final * lr last).
TEST_F(Learner, ATimeBudgetEndsTheLearningRateDecayWhereItStops) {
  const std::string d = dir("budget");
  std::string out;
  ASSERT_EQ(sh("MCIL_LEARN_TEST_STEP_DELAY_MS=20 " +
                   learn(d, 1000000, "--minutes 0.12 --set train.lr_decay_share=0.5 --set train.lr=1e-3"),
               &out),
            0)
      << out;
  EXPECT_NE(out.find("budget will stop training near step"), std::string::npos) << out;
  std::ifstream tsv(d + "/metrics.tsv");
  std::string header, line, first, last;
  std::getline(tsv, header);
  while (std::getline(tsv, line))
    if (!line.empty()) (first.empty() ? first : last) = line;
  ASSERT_FALSE(last.empty()) << out;
  auto lr_of = [&](const std::string& row) {
    std::vector<std::string> h, r;
    std::stringstream hs(header), rs(row);
    for (std::string x; std::getline(hs, x, '\t');) h.push_back(x);
    for (std::string x; std::getline(rs, x, '\t');) r.push_back(x);
    EXPECT_EQ(h.size(), r.size()) << row;
    EXPECT_EQ(h.back(), "lr") << header;
    return std::stod(r.back());
  };
  EXPECT_NEAR(lr_of(first), 1e-3, 1e-9) << first;
  EXPECT_LT(lr_of(last), 2e-4) << last << "\n" << out;
}

TEST_F(Learner, NonFiniteLossStopsWithAMessageAndKeepsTheLastGoodCheckpoint) {
  std::string out;
  const std::string d = dir("nan");
  EXPECT_EQ(sh("MCIL_LEARN_TEST_NAN_AT_STEP=15 " + learn(d, 30), &out), 3) << out;
  EXPECT_NE(out.find("non-finite loss"), std::string::npos) << out;
  EXPECT_NE(out.find("step 15"), std::string::npos) << out;
  EXPECT_NE(out.find("last good checkpoint: " + learner::checkpoint_path(d, 10)), std::string::npos) << out;
  const auto ck = learner::list_checkpoints(d);
  ASSERT_EQ(ck.size(), 1u);
  EXPECT_EQ(ck.front(), learner::checkpoint_path(d, 10));
  for (float x : load(ck.front()).values) ASSERT_TRUE(std::isfinite(x));
}

// --resume compares the checkpoint's config with the run's: a change that matters is refused
// naming the field (this used to resume silently), a shape change says "config differs" (it used
// to say "damaged"), and more steps or a time budget resume.
TEST_F(Learner, ResumeWithAChangedConfigIsRefusedNamingTheField) {
  std::string out;
  const std::string d = dir("changed");
  ASSERT_EQ(sh(learn(d, 10), &out), 0) << out;
  EXPECT_EQ(sh(learn(d, 20, "--resume --set model.action_coding=relative"), &out), 1) << out;
  EXPECT_NE(out.find("--resume: config differs from the checkpoint's: model.action_coding \"absolute\" -> "
                     "\"relative\""),
            std::string::npos)
      << out;
  EXPECT_EQ(sh(learn(d, 20, "--resume --set model.rnn_hidden=64"), &out), 1) << out;
  EXPECT_NE(out.find("--resume: config differs from the checkpoint's: model.rnn_hidden 32 -> 64"), std::string::npos)
      << out;
  EXPECT_EQ(out.find("damaged"), std::string::npos) << out;
  EXPECT_EQ(learner::list_checkpoints(d), std::vector<std::string>{learner::checkpoint_path(d, 10)});
  ASSERT_EQ(sh(learn(d, 20, "--resume --minutes 5 --set eval.replan_every=2"), &out), 0) << out;
  EXPECT_NE(out.find("at step 10"), std::string::npos) << out;
  EXPECT_EQ(load(learner::checkpoint_path(d, 20)).step, 20);
}

// a full disk under the metrics file (/dev/full: every write fails with ENOSPC; the writer used
// to ignore write errors and exit 0): before training it is an error naming the file; during
// training the run stops with a final checkpoint and exits 1 naming the file.
TEST_F(Learner, AMetricsWriteErrorIsReportedNamingTheFile) {
  std::string out;
  const std::string d = dir("metrics_full");
  EXPECT_EQ(sh(learn(d, 10, "--metrics /dev/full"), &out), 1) << out;
  EXPECT_NE(out.find("cannot write the metrics file /dev/full: No space left on device"), std::string::npos) << out;
  EXPECT_TRUE(learner::list_checkpoints(d).empty()) << out;
  ASSERT_EQ(sh(learn(d, 10), &out), 0) << out;
  // resumed, the metrics file is appended to (no header): the row of step 15 is the first write
  EXPECT_EQ(sh(learn(d, 20, "--resume --metrics /dev/full"), &out), 1) << out;
  EXPECT_NE(out.find("cannot write the metrics file /dev/full: No space left on device"), std::string::npos) << out;
  EXPECT_NE(out.find("metrics write error: stopped at step 15"), std::string::npos) << out;
  EXPECT_EQ(learner::list_checkpoints(d),
            (std::vector<std::string>{learner::checkpoint_path(d, 15), learner::checkpoint_path(d, 10)}));
}

TEST_F(Learner, BadInputIsRefusedWithAMessage) {
  std::string out;
  EXPECT_EQ(sh(learn(dir("bad1"), 0), &out), 1);
  EXPECT_NE(out.find("train.steps"), std::string::npos) << out;
  EXPECT_EQ(sh(kMcil + " learn --play " + dir("nowhere") + " --annotations " + ann() + " --checkpoint-dir " +
                   dir("bad2") + " --steps 5",
               &out),
            1);
  EXPECT_NE(out.find(dir("nowhere")), std::string::npos) << out;
  EXPECT_EQ(sh(kMcil + " learn --play " + play() + " --annotations " + dir("nowhere.bin") + " --checkpoint-dir " +
                   dir("bad3") + " --steps 5",
               &out),
            1);
  EXPECT_NE(out.find("nowhere.bin"), std::string::npos) << out;
}

}  // namespace
