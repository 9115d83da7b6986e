// live evaluation end to end, through the mcil binary on a tiny collected play set:
// - a short `mcil learn` publishes parameter versions (every train.publish_every steps) that a
//   ParamsSubscriber receives bitwise equal to the checkpoint of the same step, and Metrics;
// - `mcil learn` + 2 `mcil eval --live` processes: one is killed with SIGKILL mid-run, training
//   goes on, the other keeps reporting results tagged with newer parameter steps, a late
//   evaluator joins and reports; no episode of a version is run twice; EvalResults reach a
//   collector bound where the dashboard would be.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "evaluator/results.h"
#include "learner/publish.h"
#include "model/model.h"
#include "net/params.h"
#include "net/telemetry.h"
#include "nn/checkpoint.h"
#include "proto/config.h"

namespace fs = std::filesystem;
using namespace mcil;

namespace {

const std::string kMcil = MCIL_BINARY_DIR "/mcil";

std::string slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

int sh(const std::string& cmd, std::string* out = nullptr) {
  const std::string log =
      (fs::temp_directory_path() / ("mcil-live-test-" + std::to_string(getpid()) + ".log")).string();
  const int rc = std::system((cmd + " > " + log + " 2>&1").c_str());
  if (out) *out = slurp(log);
  fs::remove(log);
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
}

// starts `cmd` (through sh, exec'd so the pid is mcil's) with output to `log`.
pid_t start(const std::string& cmd, const std::string& log, const std::string& env = "") {
  const pid_t pid = ::fork();
  if (pid == 0) {
    const std::string c = env + " exec " + cmd + " > " + log + " 2>&1";
    ::execl("/bin/sh", "sh", "-c", c.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

// exit statuses of children reaped by alive()
std::map<pid_t, int> g_exited;

bool alive(pid_t pid) {
  if (g_exited.count(pid)) return false;
  int st = 0;
  if (::waitpid(pid, &st, WNOHANG) != pid) return true;
  g_exited[pid] = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  return false;
}

// waits for exit up to `s` seconds; the exit status, or -1 (then it is killed).
int wait_exit(pid_t pid, double s) {
  for (int i = 0; i < int(s * 20); ++i) {
    if (!alive(pid)) return g_exited[pid];
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ::kill(pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
  return -1;
}

// the results lines written so far (a line being written at the end is skipped).
std::vector<eval::EpisodeRecord> results(const std::string& path) {
  std::vector<eval::EpisodeRecord> v;
  std::ifstream in(path);
  for (std::string l; std::getline(in, l);) {
    if (l.empty() || in.eof()) continue;
    try {
      v.push_back(eval::record_from_json(l, path));
    } catch (const std::exception&) {
    }
  }
  return v;
}

class Live : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("mcil-live-" + std::to_string(getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
    std::string out;
    ASSERT_EQ(sh(kMcil + " collect --out " + play() + " --hours 0.01 --actors 1 --seed 3", &out), 0) << out;
    ASSERT_EQ(sh(kMcil + " annotate --play " + play() + " --out " + ann() + " --count 40", &out), 0) << out;
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static std::string play() { return (root_ / "play").string(); }
  static std::string ann() { return (root_ / "ann.bin").string(); }
  static std::string path(const std::string& name) { return (root_ / name).string(); }
  // loopback ports of this test process only
  static int port(int k) { return 30000 + int(getpid() % 5000) * 4 + k; }
  static std::vector<std::string> sets() {
    return {"model.mlp_hidden=32",
            "model.rnn_hidden=32",
            "train.batch_sequences=4",
            "net.params_endpoint=tcp://127.0.0.1:" + std::to_string(port(0)),
            "net.metrics_endpoint=tcp://127.0.0.1:" + std::to_string(port(1)),
            "net.results_endpoint=tcp://127.0.0.1:" + std::to_string(port(2))};
  }
  static std::string set_flags() {
    std::string s;
    for (const auto& x : sets()) s += " --set " + x;
    return s;
  }
  static proto::Config config() {
    proto::Config cfg = load_config("cpu", sets());
    cfg.mutable_replay()->set_play_dir(play());
    cfg.mutable_replay()->set_annotations(ann());
    return cfg;
  }
  void expect_published_versions_are_the_checkpoints(bool average);
  static std::string learn(const std::string& ckdir, int steps, int publish_every, int ckpt_every) {
    return kMcil + " learn --play " + play() + " --annotations " + ann() + " --checkpoint-dir " + ckdir + " --steps " +
           std::to_string(steps) + " --checkpoint-every " + std::to_string(ckpt_every) +
           " --keep 1000 --log-every 5 --threads 1 --set train.publish_every=" + std::to_string(publish_every) +
           set_flags();
  }
  static std::string live_eval(int id, const std::string& res, const std::string& extra = "") {
    return kMcil + " eval --live --id " + std::to_string(id) + " --evaluators 1 --episodes-per-task 1" +
           " --tasks open_drawer,push_red,close_sliding --set eval.stage_timeout_steps=20 --set eval.pause_steps=2 " +
           "--results " + res + set_flags() + " " + extra;
  }
  static fs::path root_;
};
fs::path Live::root_;

// with train.ema_decay the published versions are the checkpoints' running average instead.
void Live::expect_published_versions_are_the_checkpoints(bool average) {
  const proto::Config cfg = config();
  model::Model m(model::dims_from_config(cfg), 1);
  const uint64_t layout = learner::param_layout_hash(m.params());
  net::ParamsSubscriber sub(cfg, layout);
  net::ParamsSubscriber other(cfg, layout ^ 1);  // a model of another layout
  int other_got = 0;
  net::TelemetryCollector col(cfg);
  const std::string ck = path(average ? "pub-avg-ckpt" : "pub-ckpt");
  const pid_t pid = start(learn(ck, 60, 10, 10) + (average ? " --set train.ema_decay=0.9" : ""), path("pub-learn.log"),
                          "MCIL_LEARN_TEST_STEP_DELAY_MS=40");
  std::map<int64_t, std::vector<float>> versions;
  std::vector<proto::Metrics> metrics;
  const auto t0 = std::chrono::steady_clock::now();
  while (alive(pid) && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(90)) {
    if (const net::ParamsView* v = sub.next(20)) versions[v->step].assign(v->data.begin(), v->data.end());
    if (other.next(0)) ++other_got;
    while (const net::Telemetry* t = col.next(0))
      if (t->kind == proto::METRICS) metrics.push_back(t->metrics);
  }
  ASSERT_EQ(wait_exit(pid, 5), 0) << slurp(path("pub-learn.log"));
  EXPECT_NE(slurp(path("pub-learn.log")).find("publishing parameters every 10 steps"), std::string::npos);
  // conflation may skip versions, but several arrive, each at a multiple of publish_every
  ASSERT_GE(versions.size(), 3u) << slurp(path("pub-learn.log"));
  for (const auto& [step, values] : versions) {
    EXPECT_EQ(step % 10, 0) << step;
    ASSERT_GT(step, 0);
    // bitwise the parameters (or their average) of the checkpoint written at the same step
    char name[64];
    std::snprintf(name, sizeof name, "ckpt-%09lld.ckpt", static_cast<long long>(step));
    const std::string file = ck + "/" + name;
    ASSERT_TRUE(fs::exists(file)) << file;
    model::Model ref(model::dims_from_config(cfg), 1);
    std::vector<float> avg;
    EXPECT_EQ(nn::load_checkpoint(file, ref.params(), nullptr, &avg).step, step);
    ASSERT_EQ(avg.empty(), !average) << file;
    const float* want = average ? avg.data() : ref.params().value();
    ASSERT_EQ(values.size(), ref.params().size());
    EXPECT_EQ(0, std::memcmp(values.data(), want, values.size() * sizeof(float))) << "step " << step;
    if (average) {
      EXPECT_NE(0, std::memcmp(values.data(), ref.params().value(), values.size() * sizeof(float)));
    }
  }
  // the versions change as training goes on
  EXPECT_NE(versions.begin()->second, versions.rbegin()->second);
  // Metrics: every log period, with the loss terms per dataset
  ASSERT_GE(metrics.size(), 3u);
  std::set<std::string> names;
  for (const auto& v : metrics.back().values()) names.insert(v.name());
  for (const char* n : {"loss", "nll/play_goal", "kl/play_goal", "nll/play_lang", "kl/play_lang", "grad_norm",
                        "frames_per_s", "params_published"})
    EXPECT_TRUE(names.count(n)) << n;
  for (const auto& mm : metrics) EXPECT_EQ(mm.step() % 5, 0);
  // a subscriber of another layout refused every version
  EXPECT_EQ(other_got, 0);
}

TEST_F(Live, LearnerPublishesParameterVersionsEqualToItsCheckpointsAndMetrics) {
  expect_published_versions_are_the_checkpoints(false);
}

TEST_F(Live, WithARunningAverageTheLearnerPublishesTheCheckpointsAverage) {
  expect_published_versions_are_the_checkpoints(true);
}

TEST_F(Live, EvaluatorsFollowTheLearnerSurviveAKillAndALateJoinerTakesAShare) {
  const proto::Config cfg = config();
  net::TelemetryCollector col(cfg);  // where the dashboard would be
  const std::string res = path("live.jsonl");
  const pid_t learner =
      start(learn(path("live-ckpt"), 100000, 20, 1000), path("live-learn.log"), "MCIL_LEARN_TEST_STEP_DELAY_MS=20");
  const pid_t a = start(live_eval(0, res), path("eval-a.log"));
  const pid_t b = start(live_eval(10, res), path("eval-b.log"));
  std::vector<proto::EvalResult> seen;
  auto drain = [&] {
    while (const net::Telemetry* t = col.next(0))
      if (t->kind == proto::EVAL_RESULT) seen.push_back(t->result);
  };
  auto wait_for = [&](const std::function<bool()>& pred, int seconds) {
    const auto t0 = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(seconds)) {
      drain();
      if (pred()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  };
  auto by = [&](int ev) {
    std::vector<eval::EpisodeRecord> v;
    for (auto& r : results(res))
      if (!r.lost && r.evaluator == ev) v.push_back(r);
    return v;
  };
  auto logs = [&] {
    return "learner:\n" + slurp(path("live-learn.log")).substr(0, 3000) + "\nA:\n" + slurp(path("eval-a.log")) +
           "\nB:\n" + slurp(path("eval-b.log")) + "\nC:\n" + slurp(path("eval-c.log"));
  };
  // both evaluators report
  ASSERT_TRUE(wait_for([&] { return !by(0).empty() && !by(10).empty(); }, 60)) << logs();
  // SIGKILL one evaluator mid-run
  ASSERT_EQ(::kill(b, SIGKILL), 0);
  ::waitpid(b, nullptr, 0);
  int64_t newest_a = 0;
  for (const auto& r : by(0)) newest_a = std::max(newest_a, r.param_step);
  // training goes on and the other evaluator reports newer versions
  ASSERT_TRUE(wait_for(
      [&] {
        for (const auto& r : by(0))
          if (r.param_step > newest_a) return true;
        return false;
      },
      60))
      << logs();
  EXPECT_TRUE(alive(learner)) << logs();
  // a late evaluator joins, gets the newest parameters at once, and runs a share of a round
  const pid_t c = start(live_eval(20, res, "--rounds 1"), path("eval-c.log"));
  EXPECT_EQ(wait_exit(c, 60), 0) << logs();
  EXPECT_FALSE(by(20).empty()) << logs();
  EXPECT_TRUE(alive(learner)) << logs();
  // an evaluator that takes a version only every 200 steps (mcil run's --live-every-steps)
  const pid_t d = start(live_eval(30, res, "--rounds 2 --every-steps 200"), path("eval-d.log"));
  EXPECT_EQ(wait_exit(d, 90), 0) << logs() << "\nD:\n" << slurp(path("eval-d.log"));
  std::set<int64_t> d_steps;
  for (const auto& r : by(30)) d_steps.insert(r.param_step);
  ASSERT_GE(d_steps.size(), 2u) << slurp(path("eval-d.log"));
  for (auto it = std::next(d_steps.begin()); it != d_steps.end(); ++it)
    EXPECT_GE(*it - *std::prev(it), 200) << "versions " << *std::prev(it) << " and " << *it;
  EXPECT_TRUE(alive(learner)) << logs();
  // stop: SIGTERM ends the evaluator within a round and the learner with a final checkpoint
  ::kill(a, SIGTERM);
  EXPECT_EQ(wait_exit(a, 20), 0) << logs();
  ::kill(learner, SIGTERM);
  EXPECT_EQ(wait_exit(learner, 30), 0) << logs();
  EXPECT_NE(slurp(path("live-learn.log")).find("final checkpoint"), std::string::npos);

  // every result is tagged with a published step; no episode of a version ran twice
  std::set<std::pair<int64_t, int>> done;
  std::set<int> evaluators;
  for (const auto& r : results(res)) {
    if (r.lost) continue;
    EXPECT_GT(r.param_step, 0);
    EXPECT_EQ(r.param_step % 20, 0) << r.param_step;
    EXPECT_EQ(r.param_version, "learner-0");
    EXPECT_TRUE(done.insert({r.param_step, r.episode}).second)
        << "episode " << r.episode << " of step " << r.param_step << " ran twice";
    evaluators.insert(r.evaluator);
  }
  EXPECT_EQ(evaluators, (std::set<int>{0, 10, 20, 30}));
  drain();
  ASSERT_FALSE(seen.empty());
  for (const auto& e : seen) {
    EXPECT_EQ(e.suite(), "multi18");
    EXPECT_EQ(e.param_step() % 20, 0);
    EXPECT_EQ(e.stages_total(), 1);
  }
  EXPECT_NE(slurp(path("eval-c.log")).find("params step"), std::string::npos);
}

// a full disk under the results file (a link to /dev/full): the first failed append stops the
// round's workers and the evaluator exits 1 naming the file, while the learner trains on.
TEST_F(Live, AFailedResultsAppendStopsTheEvaluatorNamingTheFile) {
  const std::string res = path("full-results.jsonl");
  fs::create_symlink("/dev/full", res);
  const pid_t learner =
      start(learn(path("full-ckpt"), 100000, 20, 1000), path("full-learn.log"), "MCIL_LEARN_TEST_STEP_DELAY_MS=20");
  const pid_t ev = start(live_eval(0, res), path("full-eval.log"));
  const int rc = wait_exit(ev, 90);
  const std::string log = slurp(path("full-eval.log"));
  EXPECT_EQ(rc, 1) << log;
  EXPECT_NE(log.find("cannot append to the results file " + res + ": No space left on device"), std::string::npos)
      << log;
  EXPECT_NE(log.find("live evaluator stopped"), std::string::npos) << log;
  EXPECT_TRUE(alive(learner)) << slurp(path("full-learn.log")).substr(0, 3000);
  ::kill(learner, SIGTERM);
  EXPECT_EQ(wait_exit(learner, 30), 0) << slurp(path("full-learn.log")).substr(0, 3000);
}

TEST_F(Live, BadLiveFlagsAreRefused) {
  std::string out;
  EXPECT_NE(sh(kMcil + " eval --live --checkpoint x.ckpt", &out), 0);
  EXPECT_NE(out.find("--live takes its parameters from the learner"), std::string::npos) << out;
  EXPECT_NE(sh(kMcil + " eval --live --method scripted", &out), 0);
  EXPECT_NE(out.find("--method scripted"), std::string::npos) << out;
  EXPECT_NE(sh(kMcil + " eval --live --rounds -1", &out), 0);
  EXPECT_NE(out.find("--rounds"), std::string::npos) << out;
  EXPECT_NE(sh(kMcil + " eval --live --every-steps -5", &out), 0);
  EXPECT_NE(out.find("--every-steps"), std::string::npos) << out;
}

}  // namespace
