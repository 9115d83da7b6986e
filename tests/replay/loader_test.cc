// `mcil loader` and the learner's LoaderFeed (replay/loader.h) on a tiny collected play set:
// a batch survives BatchBuilder -> wire -> model::Batch unchanged; the feed refuses batches the
// model cannot take; two loader processes feed a receiver, one is SIGKILLed and restarted and
// every batch received equals the one its (seed, loader, nonce, index) rebuilds; a loader
// restarted with the same id and seed sends new batches (its restart nonce seeds them), not the
// ones it sent before; `mcil learn --loaders 2` trains a few steps from two loader processes and
// finishes; SIGTERM stops two learner ranks together while one of them waits for its loader.
#include "replay/loader.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "model/model.h"
#include "net/batch_channel.h"
#include "net/wire.h"
#include "proto/config.h"
#include "replay/batch_builder.h"
#include "tests/common/processes.h"

namespace fs = std::filesystem;
using namespace mcil;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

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
      (fs::temp_directory_path() / ("mcil-loader-test-" + std::to_string(getpid()) + ".log")).string();
  const int rc = std::system((cmd + " > " + log + " 2>&1").c_str());
  if (out) *out = slurp(log);
  fs::remove(log);
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128 + (WIFSIGNALED(rc) ? WTERMSIG(rc) : 0);
}

// a child process running `cmd` (exec'd by the shell, so the pid is the mcil process itself).
pid_t spawn(const std::string& cmd, const std::string& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // nothing outlives a test process killed at its timeout
    const std::string line = "exec " + cmd + " > " + log + " 2>&1";
    execl("/bin/sh", "sh", "-c", line.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

// waits up to `limit` for pid; returns its exit status (128 + signal), or -1 if still running.
int wait_for(pid_t pid, std::chrono::milliseconds limit) {
  const auto until = Clock::now() + limit;
  int status = 0;
  while (Clock::now() < until) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    std::this_thread::sleep_for(20ms);
  }
  return -1;
}

void kill_and_reap(pid_t pid) {
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
}

bool same_batch(const model::Batch& a, const model::Batch& b) {
  return a.B == b.B && a.T == b.T && a.goal == b.goal && a.lengths == b.lengths && a.states == b.states &&
         a.actions == b.actions && (a.goal != model::GoalKind::kObs || a.goal_states == b.goal_states) &&
         (a.goal != model::GoalKind::kLangScratch ||
          (a.L == b.L && a.tokens == b.tokens && a.token_lengths == b.token_lengths));
}

class Loader : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("mcil-loader-" + std::to_string(getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
    std::string out;
    ASSERT_EQ(sh(kMcil + " collect --out " + play() + " --hours 0.01 --actors 1 --seed 5", &out), 0) << out;
    ASSERT_EQ(sh(kMcil + " annotate --play " + play() + " --out " + ann() + " --count 40", &out), 0) << out;
  }
  static void TearDownTestSuite() {
    fs::remove_all(root_);
    for (const auto& e : fs::directory_iterator("/tmp"))  // ipc socket files of this process's endpoints
      if (e.path().filename().string().rfind(endpoint_stem(), 0) == 0) fs::remove(e.path());
  }
  static std::string play() { return (root_ / "play").string(); }
  static std::string ann() { return (root_ / "ann.bin").string(); }
  static std::string endpoint_stem() { return "mcil-loader-test-" + std::to_string(getpid()); }
  // ipc endpoints named by this process's pid: no port shared with any other test
  static std::string endpoint(const std::string& what) { return "ipc:///tmp/" + endpoint_stem() + "-" + what; }
  static std::vector<std::string> sets(const std::string& ep) {
    return {"model.mlp_hidden=32",      "model.rnn_hidden=32",     "train.batch_sequences=4",
            "net.batch_endpoint=" + ep, "net.peer_timeout_ms=500", "net.heartbeat_ms=100"};
  }
  static std::string set_flags(const std::string& ep) {
    std::string s;
    for (const auto& x : sets(ep)) s += " --set " + x;
    return s;
  }
  static proto::Config config(const std::string& ep) {
    proto::Config cfg = load_config("cpu", sets(ep));
    cfg.mutable_replay()->set_play_dir(play());
    cfg.mutable_replay()->set_annotations(ann());
    return cfg;
  }
  static std::string loader_cmd(const std::string& ep, int id, const std::string& extra = "") {
    return kMcil + " loader --loader-id " + std::to_string(id) + " --play " + play() + " --annotations " + ann() +
           " --every 1" + set_flags(ep) + " " + extra;
  }
  static fs::path root_;
};
fs::path Loader::root_;

TEST_F(Loader, BatchSurvivesTheWireUnchanged) {
  const proto::Config cfg = config(endpoint("unit"));
  const lang::Tokenizer tok = replay::training_tokenizer(cfg);
  replay::BatchBuilder data(cfg, &tok, 11, replay::loader_stream(3));
  const model::Model m(model::dims_from_config(cfg), 1);
  ASSERT_EQ(data.num_datasets(), 2);
  replay::BatchWire wire;
  net::EnvelopeHeader h;
  h.config_hash = config_hash(cfg);
  h.sender = "loader-3";
  const net::BatchLimits lim = net::batch_limits(cfg);
  proto::Batch pb, scratch;
  for (int step = 0; step < 3; ++step) {
    data.set_step(step);
    for (int k = 0; k < 2; ++k) {
      model::Batch built, back;
      data.build(k, 5, built);
      net::BatchView v;
      wire.to_view(built, data.name(k), &v);
      ASSERT_EQ(net::check_batch(v, lim), "");
      net::batch_to_proto(v, &pb);
      const std::string bytes = net::encode_envelope(h, proto::BATCH, pb);
      net::BatchView got;
      std::string what;
      ASSERT_EQ(net::decode_batch({reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()}, h.config_hash, lim,
                                  &scratch, &got, &what),
                net::Drop::kNone)
          << what;
      EXPECT_EQ(got.dataset, data.name(k));
      ASSERT_EQ(replay::batch_from_view(got, back), "");
      EXPECT_TRUE(same_batch(built, back)) << "dataset " << data.name(k) << " step " << step;
      EXPECT_NO_THROW(model::check_batch(back, m.batch_shape()));
    }
  }
  // loaders draw other batches than the in-process ranks and than each other
  replay::BatchBuilder rank0(cfg, &tok, 11, 0), other(cfg, &tok, 11, replay::loader_stream(4));
  model::Batch a, b, c;
  data.set_step(1), rank0.set_step(1), other.set_step(1);
  data.build(0, 5, a), rank0.build(0, 5, b), other.build(0, 5, c);
  EXPECT_FALSE(same_batch(a, b));
  EXPECT_FALSE(same_batch(a, c));
  // a goal kind the model does not know is refused with a message
  net::BatchView bad;
  bad.obs = proto::OBS_STATE;
  bad.goal = proto::GOAL_UNKNOWN;
  EXPECT_NE(replay::batch_from_view(bad, a), "");
}

TEST_F(Loader, FeedDropsBatchesTheModelCannotTake) {
  const std::string ep = endpoint("feed");
  const proto::Config cfg = config(ep);
  const lang::Tokenizer tok = replay::training_tokenizer(cfg);
  const model::Model m(model::dims_from_config(cfg), 1);
  replay::LoaderFeed feed(cfg, 0, {"play_goal", "play_lang"}, m.batch_shape(), 4);
  std::thread sender([&] {
    replay::BatchBuilder data(cfg, &tok, 1, replay::loader_stream(9));
    net::BatchSender tx(cfg, 9);
    replay::BatchWire wire;
    model::Batch b;
    net::BatchView v;
    data.set_step(0);
    data.build(0, 3, b);  // B = 3: the learner trains with 4
    wire.to_view(b, "play_goal", &v);
    tx.send(v, 5000);
    for (int k = 0; k < 2; ++k) {
      data.build(k, 4, b);
      wire.to_view(b, data.name(k), &v);
      tx.send(v, 5000);
    }
    tx.poll(300);
  });
  model::Batch out[2];
  const auto until = Clock::now() + 10s;
  const bool ok = feed.fill(out, [&] { return Clock::now() > until; });
  sender.join();
  ASSERT_TRUE(ok) << "no batches within 10 s";
  EXPECT_EQ(feed.refused(), 1u);
  EXPECT_EQ(out[0].B, 4);
  EXPECT_EQ(out[1].goal, model::GoalKind::kLangScratch);
  // nothing more comes: fill gives up when told to stop
  EXPECT_FALSE(feed.fill(out, [&, t = Clock::now() + 300ms] { return Clock::now() > t; }));
}

TEST_F(Loader, BadInputIsRefusedWithAMessage) {
  std::string out;
  EXPECT_NE(
      sh(kMcil + " loader --play " + (root_ / "nope").string() + " --annotations " + ann() + set_flags(endpoint("bad")),
         &out),
      0);
  EXPECT_NE(out.find("nope"), std::string::npos) << out;
  EXPECT_NE(sh(kMcil + " loader --loader-id -1 --play " + play() + " --annotations " + ann(), &out), 0);
  EXPECT_NE(out.find("--loader-id"), std::string::npos) << out;
  EXPECT_NE(sh(kMcil + " loader --max-batches -2 --play " + play() + " --annotations " + ann(), &out), 0);
  EXPECT_NE(out.find("--max-batches"), std::string::npos) << out;
}

TEST_F(Loader, TwoLoaderProcessesOneKilledAndRestartedBatchesKeepArrivingIntact) {
  const std::string ep = endpoint("procs");
  const proto::Config cfg = config(ep);
  const lang::Tokenizer tok = replay::training_tokenizer(cfg);
  const model::Model m(model::dims_from_config(cfg), 1);
  const std::string log1 = (root_ / "loader1.log").string(), log2 = (root_ / "loader2.log").string();
  // loaders start before the learner rank binds
  pid_t a = spawn(loader_cmd(ep, 1), log1), b = spawn(loader_cmd(ep, 2), log2);
  std::this_thread::sleep_for(300ms);
  net::BatchReceiver rx(cfg, 0);
  // every batch is rebuilt from (seed, loader, restart nonce, index) and compared
  std::map<std::pair<uint32_t, uint64_t>, std::unique_ptr<replay::BatchBuilder>> rebuild;
  std::map<uint32_t, int> count;
  // each process sends every dataset's batches with indices 0, 1, 2, ... in order, over one
  // connection: a duplicate or a gap shows as an index other than the next one expected
  std::map<std::tuple<uint32_t, uint64_t, std::string>, uint64_t> next_index;
  int mismatches = 0, malformed = 0, out_of_sequence = 0;
  model::Batch got, want;
  auto receive_until = [&](auto done, Clock::duration limit) {
    const auto until = Clock::now() + limit;
    while (!done() && Clock::now() < until) {
      const net::BatchView* v = rx.next("", 100);
      if (!v) continue;
      ++count[v->loader_id];
      uint64_t& expected = next_index[{v->loader_id, v->loader_nonce, std::string(v->dataset)}];
      if (v->batch_index != expected) {
        ++out_of_sequence;
        ADD_FAILURE() << "loader " << v->loader_id << " (nonce " << v->loader_nonce << ") sent " << v->dataset
                      << " batch " << v->batch_index << " where " << expected << " was next";
      }
      expected = v->batch_index + 1;
      if (!replay::batch_from_view(*v, got).empty()) {
        ++malformed;
        continue;
      }
      try {
        model::check_batch(got, m.batch_shape());
      } catch (const std::exception&) {
        ++malformed;
      }
      auto& r = rebuild[{v->loader_id, v->loader_nonce}];
      if (!r)
        r = std::make_unique<replay::BatchBuilder>(cfg, &tok, v->loader_seed,
                                                   replay::loader_stream(v->loader_id, v->loader_nonce));
      r->set_step(int64_t(v->batch_index));
      r->build(v->dataset == "play_goal" ? 0 : 1, v->B, want);
      mismatches += !same_batch(got, want);
    }
    return done();
  };
  ASSERT_TRUE(receive_until([&] { return count[1] >= 10 && count[2] >= 10; }, 20s))
      << "both loaders should deliver; logs:\n"
      << slurp(log1) << slurp(log2);

  kill_and_reap(a);
  const int c1 = count[1], c2 = count[2];
  ASSERT_TRUE(receive_until([&] { return count[2] >= c2 + 30; }, 15s)) << "starved after a loader died";
  EXPECT_LE(count[1] - c1, cfg.net().batch_credits() * 2) << "only batches in flight from the dead loader";

  const int before = count[1];
  a = spawn(loader_cmd(ep, 1), log1);
  ASSERT_TRUE(receive_until([&] { return count[1] >= before + 10; }, 20s)) << "restarted loader not heard:\n"
                                                                           << slurp(log1);
  EXPECT_EQ(mismatches, 0);
  EXPECT_EQ(malformed, 0);
  EXPECT_EQ(out_of_sequence, 0);
  std::set<uint64_t> nonces_of_1;
  for (const auto& [key, n] : next_index)
    if (std::get<0>(key) == 1) nonces_of_1.insert(std::get<1>(key));
  EXPECT_EQ(nonces_of_1.size(), 2u) << "loader 1 before and after its restart, each with its own sequence";
  EXPECT_EQ(rx.drops().total(), 0u);

  // SIGTERM: a clean exit with a summary line
  kill(a, SIGTERM);
  kill(b, SIGTERM);
  EXPECT_EQ(wait_for(a, 5000ms), 0);
  EXPECT_EQ(wait_for(b, 5000ms), 0);
  EXPECT_NE(slurp(log2).find("loader 2: sent"), std::string::npos) << slurp(log2);
}

// Slurm restarts a loader with the same --loader-id and --seed: the restarted process must not
// send the batches its predecessor sent (they would be trained on twice). Its batch indices start
// again at 0, so each (dataset, index) of the first process is compared with the second's.
TEST_F(Loader, RestartedWithTheSameIdAndSeedSendsNewBatches) {
  const std::string ep = endpoint("restart");
  const proto::Config cfg = config(ep);
  const std::string log = (root_ / "restart.log").string();
  net::BatchReceiver rx(cfg, 0);
  auto content = [](const net::BatchView& v) {
    std::string s(reinterpret_cast<const char*>(v.states.data()), v.states.size_bytes());
    s.append(reinterpret_cast<const char*>(v.actions.data()), v.actions.size_bytes());
    s.append(reinterpret_cast<const char*>(v.lengths.data()), v.lengths.size_bytes());
    return s;
  };
  // (dataset, batch index) -> content, and every content, of the first process
  std::map<std::pair<std::string, uint64_t>, std::string> first;
  std::set<std::string> first_contents;
  std::set<uint64_t> nonces;
  pid_t a = spawn(loader_cmd(ep, 1, "--seed 7"), log);
  for (auto until = Clock::now() + 60s; first.size() < 8 && Clock::now() < until;) {
    const net::BatchView* v = rx.next("", 100);
    if (!v) continue;
    nonces.insert(v->loader_nonce);
    first[{std::string(v->dataset), v->batch_index}] = content(*v);
    first_contents.insert(content(*v));
  }
  kill_and_reap(a);
  ASSERT_GE(first.size(), 8u) << "the first loader process did not deliver:\n" << slurp(log);
  // what the dead process had in flight arrives now, before its successor starts
  for (auto until = Clock::now() + 2s; Clock::now() < until;)
    if (const net::BatchView* v = rx.next("", 50)) first_contents.insert(content(*v));

  a = spawn(loader_cmd(ep, 1, "--seed 7"), log);
  int again = 0, same_index = 0, resent = 0, late = 0;
  for (auto until = Clock::now() + 60s; again < 8 && Clock::now() < until;) {
    const net::BatchView* v = rx.next("", 100);
    if (!v) continue;
    // one the dead process had in flight, drained only now (a loaded machine): not the successor's
    if (nonces.count(v->loader_nonce)) {
      ++late;
      first_contents.insert(content(*v));
      continue;
    }
    ++again;
    EXPECT_EQ(v->loader_id, 1u);
    resent += first_contents.count(content(*v)) > 0;
    auto it = first.find({std::string(v->dataset), v->batch_index});
    if (it != first.end()) {
      ++same_index;
      EXPECT_TRUE(it->second != content(*v)) << "batch " << v->batch_index << " of " << v->dataset << " sent again";
    }
  }
  kill(a, SIGTERM);
  EXPECT_EQ(wait_for(a, 30000ms), 0);
  ASSERT_GE(again, 8) << "the restarted loader did not deliver (" << late
                      << " batches came with its predecessor's nonce):\n"
                      << slurp(log);
  EXPECT_LE(late, cfg.net().batch_credits() * 2) << "only the dead process's batches in flight carry its nonce";
  EXPECT_EQ(resent, 0) << "batches of the first process came again after the restart";
  EXPECT_GT(same_index, 0) << "the restarted loader's indices should start again at 0";
  EXPECT_EQ(rx.restarts(), 1u) << "the learner rank should see one restart of loader-1";
  EXPECT_EQ(rx.duplicate_ids(), 0u) << "a restart is not two live loaders with one id";
  EXPECT_EQ(rx.drops().total(), 0u);
}

TEST_F(Loader, LearnFromTwoLoadersFinishes) {
  const std::string ep = endpoint("learn");
  const std::string ck = (root_ / "ck").string();
  const std::string log1 = (root_ / "l1.log").string(), log2 = (root_ / "l2.log").string(),
                    llog = (root_ / "learn.log").string();
  pid_t a = spawn(loader_cmd(ep, 1), log1), b = spawn(loader_cmd(ep, 2), log2);
  const pid_t learner =
      spawn(kMcil + " learn --loaders 2 --play " + play() + " --annotations " + ann() + " --checkpoint-dir " + ck +
                " --steps 12 --checkpoint-every 6 --log-every 4 --threads 1" + set_flags(ep),
            llog);
  const int rc = wait_for(learner, 90000ms);
  if (rc < 0) kill_and_reap(learner);
  kill(a, SIGTERM);
  kill(b, SIGTERM);
  EXPECT_EQ(wait_for(a, 5000ms), 0);
  EXPECT_EQ(wait_for(b, 5000ms), 0);
  const std::string text = slurp(llog);
  ASSERT_EQ(rc, 0) << text;
  EXPECT_NE(text.find("taking batches from 2 loader(s)"), std::string::npos) << text;
  EXPECT_NE(text.find("final checkpoint"), std::string::npos) << text;
  // metrics.tsv: a data_ms column, one row per log period, finite values
  std::ifstream tsv(ck + "/metrics.tsv");
  std::string header;
  std::getline(tsv, header);
  EXPECT_NE(header.find("\tdata_ms"), std::string::npos) << header;
  int rows = 0;
  for (std::string l; std::getline(tsv, l);) {
    ++rows;
    const double ms = std::stod(l.substr(l.rfind('\t') + 1));
    EXPECT_GE(ms, 0.0);
  }
  EXPECT_EQ(rows, 3);
  // both loaders fed it
  EXPECT_NE(slurp(log1).find("loader 1: sent"), std::string::npos);
  EXPECT_NE(slurp(log2).find("loader 2: sent"), std::string::npos);
  // with too few ranks configured the learner refuses at once
  std::string out;
  EXPECT_NE(sh(kMcil + " learn --loaders 1 --play " + play() + " --annotations " + ann() + " --checkpoint-dir " +
                   (root_ / "ck2").string() + " --steps 2" + set_flags(ep) + " --set net.learner_ranks=2",
               &out),
            0);
  EXPECT_NE(out.find("net.learner_ranks"), std::string::npos) << out;
}

// SIGTERM to a two-rank learner while rank 1 waits for batches (its only loader SIGSTOPped) and
// rank 0, fed by its own loader, has gone on to the next step: both ranks stop together with a
// final checkpoint, exit 0, within seconds. This used to hang: rank 1 left the loop while waiting
// and sat in the closing barrier, rank 0 sat in the step's gradient allreduce.
TEST_F(Loader, SigtermStopsTwoRanksWhileOneWaitsForItsLoader) {
  const std::string ep = endpoint("ranks");
  const std::string ck = (root_ / "ck-ranks").string();
  const std::string log0 = (root_ / "r0.log").string(), log1 = (root_ / "r1.log").string(),
                    llog = (root_ / "ranks.log").string();
  // each loader sees one rank: loader 1 rank 0's endpoint, loader 2 rank 1's
  const pid_t a = spawn(loader_cmd(ep, 1, "--set net.learner_ranks=1"), log0);
  const pid_t b =
      spawn(loader_cmd(ep, 2, "--set net.learner_ranks=1 --set net.batch_endpoint=" + net::rank_endpoint(ep, 1)), log1);
  const pid_t learner = spawn(
      "env OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 "
      "mpirun --oversubscribe -np 2 " +
          kMcil + " learn --loaders 1 --play " + play() + " --annotations " + ann() + " --checkpoint-dir " + ck +
          " --steps 1000000 --checkpoint-every 1000000 --log-every 2 --threads 1" + set_flags(ep) +
          " --set net.learner_ranks=2",
      llog);
  bool reaped = false;  // mpirun waited for: its pid may be another process's by now
  const auto stop_all = [&] {
    for (pid_t p : mcil::testing::pids_with_arg(ck, "learn")) kill(p, SIGKILL);
    if (!reaped) kill_and_reap(learner);
    kill(b, SIGCONT);
    kill_and_reap(a);
    kill_and_reap(b);
  };
  // training runs (a metrics row of step 4), then rank 1 starves: its loader stopped, it logs that
  // it has waited 10 s
  const auto until = Clock::now() + 90s;
  int early = 0;
  bool exited = false;
  while (slurp(ck + "/metrics.tsv").find("\n4\t") == std::string::npos && Clock::now() < until &&
         !(exited = reaped = waitpid(learner, &early, WNOHANG) == learner))
    std::this_thread::sleep_for(50ms);
  if (slurp(ck + "/metrics.tsv").find("\n4\t") == std::string::npos) {
    stop_all();
    FAIL() << "the two ranks did not reach step 4" << (exited ? " (mpirun exited)" : "") << ":\n" << slurp(llog);
  }
  kill(b, SIGSTOP);
  const size_t stopped_at = slurp(llog).size();
  const auto starving = [&] { return slurp(llog).find("no batch of", stopped_at) != std::string::npos; };
  while (!starving() && Clock::now() < until + 30s) std::this_thread::sleep_for(50ms);
  const std::vector<pid_t> ranks = mcil::testing::pids_with_arg(ck, "learn");
  if (!starving() || ranks.size() != 3) {  // mpirun and its 2 ranks
    stop_all();
    FAIL() << "rank 1 did not wait for its loader, or not mpirun and 2 ranks (" << ranks.size() << " processes):\n"
           << slurp(llog);
  }
  // as a scheduler stops a job step: SIGTERM to every task (not to mpirun, which would kill the
  // ranks a moment after passing it on)
  for (pid_t p : ranks)
    if (p != learner) kill(p, SIGTERM);
  const int rc = wait_for(learner, 30000ms);
  reaped = rc >= 0;
  const std::string text = slurp(llog);
  stop_all();
  ASSERT_EQ(rc, 0) << (rc < 0 ? "the ranks hung after SIGTERM" : "exit status") << ":\n" << text;
  EXPECT_NE(text.find("stop signal"), std::string::npos) << text;
  const size_t at = text.find("final checkpoint: ");
  ASSERT_NE(at, std::string::npos) << text;
  const size_t step_at = text.find("(step ", at);
  ASSERT_NE(step_at, std::string::npos) << text;
  EXPECT_GE(std::stoll(text.substr(step_at + 6)), 4) << text;
  int files = 0;
  for (const auto& e : fs::directory_iterator(ck)) files += e.path().extension() == ".ckpt";
  EXPECT_EQ(files, 1) << "the stop checkpoint alone (--checkpoint-every is past the run)";
}

}  // namespace
