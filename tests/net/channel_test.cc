// batch transport, params and telemetry within one process (threads), over ipc sockets.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <set>
#include <thread>
#include <tuple>
#include <vector>

#include "net/batch_channel.h"
#include "net/curve.h"
#include "net/params.h"
#include "net/socket_util.h"
#include "net/synthetic.h"
#include "net/telemetry.h"
#include "tests/net/test_util.h"

namespace mcil::net {
namespace {

using namespace std::chrono_literals;
using testing::test_config;

// sends `n` batches alternating over the config's datasets (or only `only`), from one loader.
void send_batches(const proto::Config& cfg, uint32_t id, int n, std::atomic<int>* sent, const std::string& only = "") {
  BatchSender tx(cfg, id);
  std::vector<std::unique_ptr<SyntheticBatch>> gens;
  for (const auto& d : cfg.train().datasets())
    if (only.empty() || d.name() == only)
      gens.push_back(
          std::make_unique<SyntheticBatch>(cfg, d.name(), goal_kind_from_name(d.goal()), proto::OBS_STATE, 4));
  for (int i = 0; i < n; ++i) {
    auto& g = *gens[i % gens.size()];
    g.fill(id, i);
    ASSERT_GE(tx.send(g.view(), 10000), 0) << "no credit within 10 s";
    if (sent) ++*sent;
  }
  // stay up until the receiver has taken what it wants (our socket closing drops queued batches).
  for (int i = 0; i < 20; ++i) tx.poll(10);
}

TEST(BatchChannel, DeliversWellFormedBatchesWithTheirContent) {
  const auto cfg = test_config("deliver");
  BatchReceiver rx(cfg, 0);
  std::thread t(send_batches, cfg, 5, 20, nullptr, "");
  std::map<std::string, SyntheticBatch> want;
  for (const auto& d : cfg.train().datasets())
    want.emplace(d.name(), SyntheticBatch(cfg, d.name(), goal_kind_from_name(d.goal()), proto::OBS_STATE, 4));
  std::set<uint64_t> seen;
  for (int i = 0; i < 20; ++i) {
    const BatchView* b = rx.next("", 5000);
    ASSERT_NE(b, nullptr) << "batch " << i << " did not arrive";
    EXPECT_EQ(b->loader_id, 5u);
    EXPECT_EQ(b->sender, "loader-5");
    auto& g = want.at(std::string(b->dataset));
    g.fill(5, b->batch_index);
    ASSERT_EQ(b->states.size(), g.view().states.size());
    EXPECT_EQ(std::memcmp(b->states.data(), g.view().states.data(), b->states.size_bytes()), 0);
    EXPECT_EQ(std::memcmp(b->actions.data(), g.view().actions.data(), b->actions.size_bytes()), 0);
    seen.insert(b->batch_index);
  }
  t.join();
  EXPECT_EQ(rx.batches(), 20u);
  EXPECT_EQ(rx.drops().total(), 0u);
}

// a learner that takes nothing holds its loader at exactly the granted credit.
TEST(BatchChannel, SlowReceiverBlocksTheSenderAtItsCredit) {
  const auto cfg = test_config("flow", {"net.batch_credits=3"});
  BatchReceiver rx(cfg, 0);
  std::atomic<int> sent{0};
  std::atomic<bool> stop{false};
  std::thread t([&] {
    BatchSender tx(cfg, 1);
    SyntheticBatch g(cfg, "play_goal", proto::GOAL_STATE, proto::OBS_STATE, 4);
    while (!stop) {
      if (tx.send(g.view(), 50) >= 0) ++sent;
    }
  });
  const auto until = std::chrono::steady_clock::now() + 1500ms;
  while (std::chrono::steady_clock::now() < until) rx.poll(20);  // hear the loader, take nothing
  EXPECT_EQ(sent.load(), 3) << "sender went past its credit (or never got any)";
  EXPECT_EQ(rx.stashed(), 3u);
  // taking one batch lets exactly one more through.
  ASSERT_NE(rx.next("play_goal", 1000), nullptr);
  const auto until2 = std::chrono::steady_clock::now() + 800ms;
  while (std::chrono::steady_clock::now() < until2) rx.poll(20);
  EXPECT_EQ(sent.load(), 4);
  // a fast receiver is not starved: the next 50 arrive without waiting long.
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < 50; ++i) ASSERT_NE(rx.next("play_goal", 2000), nullptr);
  EXPECT_LT(std::chrono::steady_clock::now() - start, 5s);
  stop = true;
  t.join();
}

TEST(BatchChannel, TwoLoadersOneLearnerDistinctBatches) {
  const auto cfg = test_config("two");
  BatchReceiver rx(cfg, 0);
  std::thread a(send_batches, cfg, 1, 40, nullptr, ""), b(send_batches, cfg, 2, 40, nullptr, "");
  std::set<std::tuple<uint32_t, std::string, uint64_t>> got;
  std::set<uint32_t> loaders;
  for (int i = 0; i < 80; ++i) {
    const BatchView* v = rx.next("", 5000);
    ASSERT_NE(v, nullptr);
    EXPECT_TRUE(got.emplace(v->loader_id, std::string(v->dataset), v->batch_index).second) << "duplicate batch";
    loaders.insert(v->loader_id);
  }
  a.join();
  b.join();
  EXPECT_EQ(got.size(), 80u);
  EXPECT_EQ(loaders, (std::set<uint32_t>{1, 2}));
  auto peers = rx.peers();
  EXPECT_EQ(peers.size(), 2u);
}

TEST(BatchChannel, TwoRanksGetDisjointBatches) {
  const auto cfg = test_config("ranks", {"net.learner_ranks=2"});
  BatchReceiver r0(cfg, 0), r1(cfg, 1);
  EXPECT_NE(r0.endpoint(), r1.endpoint());
  std::thread t(send_batches, cfg, 9, 60, nullptr, "");
  std::set<uint64_t> s0, s1;
  auto key = [](const BatchView* v) { return v->batch_index * 2 + (v->dataset == "play_lang"); };
  while (s0.size() + s1.size() < 60) {
    if (const BatchView* v = r0.next("", 20)) s0.insert(key(v));
    if (const BatchView* v = r1.next("", 20)) s1.insert(key(v));
  }
  t.join();
  EXPECT_GT(s0.size(), 5u);
  EXPECT_GT(s1.size(), 5u);
  for (auto k : s0) EXPECT_EQ(s1.count(k), 0u) << "batch went to both ranks";
}

// the MCIL learner holds one batch per dataset; asking per dataset stashes the others.
TEST(BatchChannel, NextPerDatasetKeepsBothViewsValid) {
  const auto cfg = test_config("perds");
  BatchReceiver rx(cfg, 0);
  std::thread t(send_batches, cfg, 3, 12, nullptr, "");
  SyntheticBatch gg(cfg, "play_goal", proto::GOAL_STATE, proto::OBS_STATE, 4);
  SyntheticBatch gl(cfg, "play_lang", proto::GOAL_LANG_TOKENS, proto::OBS_STATE, 4);
  for (int step = 0; step < 6; ++step) {
    const BatchView* lang = rx.next("play_lang", 5000);
    const BatchView* goal = rx.next("play_goal", 5000);
    ASSERT_NE(lang, nullptr);
    ASSERT_NE(goal, nullptr);
    EXPECT_EQ(lang->goal, proto::GOAL_LANG_TOKENS);
    EXPECT_EQ(goal->goal, proto::GOAL_STATE);
    gl.fill(3, lang->batch_index);
    gg.fill(3, goal->batch_index);
    EXPECT_EQ(std::memcmp(lang->tokens.data(), gl.view().tokens.data(), lang->tokens.size_bytes()), 0);
    EXPECT_EQ(std::memcmp(goal->goal_state.data(), gg.view().goal_state.data(), goal->goal_state.size_bytes()), 0);
  }
  t.join();
  EXPECT_THROW(rx.next("demo_lang", 0), NetError);
}

// raw sockets throw everything wrong at a rank; it counts, logs, and keeps serving.
TEST(BatchChannel, ForeignAndMalformedMessagesAreDroppedAndCounted) {
  const auto cfg = test_config("bad");
  BatchReceiver rx(cfg, 0);
  zmq::context_t ctx(1);
  zmq::socket_t raw(ctx, zmq::socket_type::dealer);
  raw.set(zmq::sockopt::linger, 0);
  raw.connect(rx.endpoint());
  EnvelopeHeader good{config_hash(cfg), "evil-1", 1};
  EnvelopeHeader foreign{config_hash(cfg) ^ 1, "foreign-1", 1};
  SyntheticBatch g(cfg, "play_goal", proto::GOAL_STATE, proto::OBS_STATE, 4);
  proto::Batch pb;
  batch_to_proto(g.view(), &pb);
  auto send = [&](const std::string& s) { raw.send(zmq::buffer(s)); };
  send("not a protobuf at all");
  send(encode_envelope(foreign, proto::BATCH, pb));
  proto::Envelope v2;
  v2.set_version(kWireVersion + 1);
  v2.set_config_hash(config_hash(cfg));
  v2.set_kind(proto::BATCH);
  v2.set_payload(pb.SerializeAsString());
  send(v2.SerializeAsString());
  send(encode_envelope(good, proto::PARAMS, proto::Params()));  // wrong kind for this socket
  proto::Batch broken = pb;
  broken.mutable_states()->resize(broken.states().size() - 4);
  send(encode_envelope(good, proto::BATCH, broken));
  proto::Batch other = pb;
  other.set_dataset("nobody_asked");
  send(encode_envelope(good, proto::BATCH, other));
  std::string truncated = encode_envelope(good, proto::BATCH, pb);
  truncated.resize(truncated.size() / 2);
  send(truncated);
  raw.send(zmq::str_buffer("two"), zmq::send_flags::sndmore);
  raw.send(zmq::str_buffer("frames"));
  std::atomic<int> sent{0};
  std::thread t(send_batches, cfg, 4, 6, &sent, "");
  for (int i = 0; i < 6; ++i) ASSERT_NE(rx.next("", 5000), nullptr);
  t.join();
  const auto& d = rx.drops();
  EXPECT_EQ(d.count(Drop::kMalformed), 3u);  // garbage, truncated, two frames
  EXPECT_EQ(d.count(Drop::kConfigHash), 1u);
  EXPECT_EQ(d.count(Drop::kVersion), 1u);
  EXPECT_EQ(d.count(Drop::kKind), 1u);
  EXPECT_EQ(d.count(Drop::kShape), 1u);
  EXPECT_EQ(d.count(Drop::kDataset), 1u);
  EXPECT_EQ(rx.batches(), 6u);
}

TEST(BatchChannel, SenderRefusesABadBatchByName) {
  const auto cfg = test_config("refuse");
  BatchSender tx(cfg, 1);
  SyntheticBatch g(cfg, "play_goal", proto::GOAL_STATE, proto::OBS_STATE, 4);
  BatchView v = g.view();
  v.actions = v.actions.subspan(0, 10);
  try {
    tx.send(v, 0);
    FAIL() << "no exception";
  } catch (const NetError& e) {
    EXPECT_NE(std::string(e.what()).find("actions has 10"), std::string::npos) << e.what();
  }
}

// loaders may start first, and the learner may go away and come back.
TEST(BatchChannel, LoaderBeforeLearnerAndLearnerRestart) {
  const auto cfg = test_config("order");
  std::atomic<int> sent{0};
  std::atomic<bool> stop{false};
  std::thread t([&] {
    BatchSender tx(cfg, 2);
    SyntheticBatch g(cfg, "play_goal", proto::GOAL_STATE, proto::OBS_STATE, 4);
    for (uint64_t i = 0; !stop; ++i) {
      g.fill(2, i);
      if (tx.send(g.view(), 50) >= 0) ++sent;
    }
  });
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(sent.load(), 0);
  {
    BatchReceiver rx(cfg, 0);
    for (int i = 0; i < 10; ++i) ASSERT_NE(rx.next("play_goal", 3000), nullptr) << "first learner, batch " << i;
  }
  std::this_thread::sleep_for(300ms);  // learner gone
  {
    BatchReceiver rx(cfg, 0);
    for (int i = 0; i < 10; ++i) ASSERT_NE(rx.next("play_goal", 5000), nullptr) << "restarted learner, batch " << i;
  }
  stop = true;
  t.join();
}

TEST(Params, LateSubscriberGetsTheLatestAndThenTheNext) {
  const auto cfg = test_config("params");
  ParamsPublisher pub(cfg);
  std::vector<float> p(1 << 20);  // 4 MB
  for (size_t i = 0; i < p.size(); ++i) p[i] = static_cast<float>(i) * 0.5f;
  pub.publish(10, 0xabc, p);
  std::this_thread::sleep_for(200ms);  // published before anyone listens
  ParamsSubscriber sub(cfg, 0xabc);
  const ParamsView* v = sub.next(3000);
  ASSERT_NE(v, nullptr) << "late subscriber got nothing";
  EXPECT_EQ(v->step, 10);
  EXPECT_EQ(v->layout_hash, 0xabcu);
  ASSERT_EQ(v->data.size(), p.size());
  EXPECT_EQ(std::memcmp(v->data.data(), p.data(), p.size() * 4), 0);
  EXPECT_EQ(sub.next(300), nullptr) << "the same publication came twice";
  p[123] = -1;
  pub.publish(20, 0xabc, p);
  v = sub.next(3000);
  ASSERT_NE(v, nullptr);
  EXPECT_EQ(v->step, 20);
  EXPECT_EQ(v->data[123], -1.0f);
  // a subscriber for another layout refuses, with a count.
  ParamsSubscriber other(cfg, 0xdef);
  EXPECT_EQ(other.next(500), nullptr);
  EXPECT_GE(other.drops().count(Drop::kShape), 1u);
}

// a subscriber that does not read while publications 2..6 go out gets the newest, not all five.
// Each publication is known to be on the wire before the next is made: a second subscriber that
// reads at once (`probe`) receives it. (This used to sleep 30 ms between publications and 200 ms
// before reading, which a loaded machine can outlast.) Without conflation the slow subscriber
// would return 2, 3, 4, 5 and 6 in turn.
TEST(Params, SlowSubscriberSeesTheNewest) {
  const auto cfg = test_config("conflate");
  ParamsPublisher pub(cfg);
  ParamsSubscriber sub(cfg), probe(cfg);
  // small publications: whatever is queued when the subscriber's I/O thread runs arrives in one go
  std::vector<float> p(16, 1.f);
  pub.publish(1, 1, p);
  const ParamsView* v = sub.next(10000);
  ASSERT_NE(v, nullptr);
  EXPECT_EQ(v->step, 1);
  // the probe: the newest publication it is handed, waiting up to 10 s for `step`
  auto probe_sees = [&](int64_t step) {
    const auto until = std::chrono::steady_clock::now() + 10s;
    while (std::chrono::steady_clock::now() < until)
      if (const ParamsView* q = probe.next(100); q && q->step == step) return true;
    return false;
  };
  ASSERT_TRUE(probe_sees(1)) << "the probe subscriber got nothing";
  for (int s = 2; s <= 6; ++s) {
    pub.publish(s, 1, p);
    ASSERT_TRUE(probe_sees(s)) << "publication " << s << " did not go out within 10 s";
  }
  // all five were sent; the slow subscriber now reads until it has the newest
  std::vector<int64_t> got;
  const auto until = std::chrono::steady_clock::now() + 10s;
  while ((got.empty() || got.back() != 6) && std::chrono::steady_clock::now() < until)
    if (const ParamsView* w = sub.next(100)) got.push_back(w->step);
  ASSERT_FALSE(got.empty()) << "the slow subscriber got nothing";
  EXPECT_EQ(got.back(), 6) << "the newest publication should reach it";
  EXPECT_TRUE(std::is_sorted(got.begin(), got.end()));
  // the five went out one by one before the first read: what the subscriber holds then (the
  // newest that had reached it), and the newest once the rest arrived, never one per publication
  EXPECT_LE(got.size(), 2u) << "conflation should keep only the newest; got " << got.size() << " of 5, first "
                            << got.front();
  EXPECT_EQ(sub.next(200), nullptr) << "nothing after the newest";
}

TEST(Telemetry, LateDashboardGetsMetricsResultsAndHealth) {
  const auto cfg = test_config("telemetry");
  TelemetryPublisher learner(cfg, Stream::kMetrics, "learner", 0);
  TelemetryPublisher eval(cfg, Stream::kResults, "evaluator", 1);
  std::this_thread::sleep_for(200ms);  // both running before the dashboard
  TelemetryCollector dash(cfg);
  bool got_metrics = false, got_result = false;
  const auto until = std::chrono::steady_clock::now() + 5s;
  int step = 0;
  while (!(got_metrics && got_result) && std::chrono::steady_clock::now() < until) {
    proto::Metrics m;
    m.set_step(++step);
    auto* v = m.add_values();
    v->set_name("loss/play_goal");
    v->set_value(1.5);
    learner.send(m);
    proto::EvalResult r;
    r.set_suite("multi18");
    r.set_task("open_drawer");
    r.set_success(true);
    eval.send(r);
    while (const Telemetry* t = dash.next(20)) {
      if (t->kind == proto::METRICS) {
        EXPECT_EQ(t->sender, "learner-0");
        EXPECT_EQ(t->metrics.values(0).name(), "loss/play_goal");
        got_metrics = true;
      }
      if (t->kind == proto::EVAL_RESULT) {
        EXPECT_EQ(t->result.task(), "open_drawer");
        got_result = true;
      }
    }
  }
  EXPECT_TRUE(got_metrics);
  EXPECT_TRUE(got_result);
  auto peers = dash.peers();
  ASSERT_EQ(peers.size(), 2u);
  for (auto& p : peers) EXPECT_TRUE(p.alive()) << p.sender();
  EXPECT_EQ(dash.drops().total(), 0u);
}

// with net.curve_key_dir, only holders of the client key get through; strangers are refused.
TEST(Curve, OnlyAuthorizedClientsDeliver) {
  const std::string dir = "/tmp/mcil-net-" + std::to_string(getpid()) + "-keys";
  const std::string stranger = dir + "-stranger";
  curve_keygen(dir);
  curve_keygen(stranger);
  // the stranger knows the server's public key but has its own client pair.
  std::filesystem::copy_file(dir + "/server.pub", stranger + "/server.pub",
                             std::filesystem::copy_options::overwrite_existing);
  EXPECT_EQ(std::filesystem::status(dir + "/client.secret").permissions() & std::filesystem::perms::others_read,
            std::filesystem::perms::none);
  const auto cfg = test_config("curve", {"net.curve_key_dir=" + dir});
  auto bad_cfg = cfg;
  bad_cfg.mutable_net()->set_curve_key_dir(stranger);
  auto plain_cfg = cfg;
  plain_cfg.mutable_net()->set_curve_key_dir("");
  BatchReceiver rx(cfg, 0);
  std::atomic<int> bad_sent{0}, plain_sent{0};
  std::atomic<bool> stop{false};
  auto intruder = [&](proto::Config c, std::atomic<int>* n) {
    BatchSender tx(c, 66);
    SyntheticBatch g(c, "play_goal", proto::GOAL_STATE, proto::OBS_STATE, 4);
    while (!stop)
      if (tx.send(g.view(), 50) >= 0) ++*n;
  };
  std::thread t1(intruder, bad_cfg, &bad_sent), t2(intruder, plain_cfg, &plain_sent);
  std::thread good(send_batches, cfg, 7, 10, nullptr, "");
  for (int i = 0; i < 10; ++i) {
    const BatchView* v = rx.next("", 5000);
    ASSERT_NE(v, nullptr);
    EXPECT_EQ(v->loader_id, 7u);
  }
  good.join();
  EXPECT_EQ(rx.next("", 500), nullptr);
  stop = true;
  t1.join();
  t2.join();
  EXPECT_EQ(bad_sent.load(), 0);
  EXPECT_EQ(plain_sent.load(), 0);
  EXPECT_GE(rx.auth_refused(), 1u);
  // a missing key file is named.
  auto missing = cfg;
  missing.mutable_net()->set_curve_key_dir(dir + "-nowhere");
  try {
    BatchReceiver r2(missing, 3);
    FAIL() << "no exception";
  } catch (const NetError& e) {
    EXPECT_NE(std::string(e.what()).find("server.secret"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
  std::filesystem::remove_all(stranger);
}

// a loader restarted under its id (new nonce, the old one silent) is a restart; two processes
// with one id, both heard, are reported once per pair; the table forgets silent processes.
TEST(Health, NonceTableTellsRestartsFromTwoLiveProcesses) {
  using std::chrono::milliseconds;
  NonceTable t(milliseconds(1000), milliseconds(5000));
  const auto t0 = NonceTable::Clock::now();
  NonceTable::Process self, other;
  EXPECT_EQ(t.heard("loader-1", 0, 0, "", t0, &self, &other), NonceTable::Event::kNone) << "no nonce: not tracked";
  EXPECT_EQ(t.heard("loader-1", 11, 100, "h", t0, &self, &other), NonceTable::Event::kFirst);
  EXPECT_EQ(t.heard("loader-1", 11, 0, "", t0 + milliseconds(500), &self, &other), NonceTable::Event::kNone);
  // restarted: the old process is never heard again, even if its last messages are drained late
  EXPECT_EQ(t.heard("loader-1", 22, 101, "h", t0 + milliseconds(600), &self, &other), NonceTable::Event::kRestart);
  EXPECT_EQ(other.nonce, 11u);
  EXPECT_EQ(other.pid, 100);
  EXPECT_EQ(self.pid, 101);
  EXPECT_EQ(t.heard("loader-1", 11, 0, "", t0 + milliseconds(610), &self, &other), NonceTable::Event::kNone);
  for (int i = 1; i <= 20; ++i)
    EXPECT_EQ(t.heard("loader-1", 22, 0, "", t0 + milliseconds(600 + 200 * i), &self, &other),
              NonceTable::Event::kNone);
  EXPECT_EQ(t.restarts(), 1u);
  EXPECT_EQ(t.duplicates(), 0u);
  // a second live process under loader-2: warned once, however long both go on
  EXPECT_EQ(t.heard("loader-2", 33, 0, "", t0, &self, &other), NonceTable::Event::kFirst);
  EXPECT_EQ(t.heard("loader-2", 44, 0, "", t0 + milliseconds(100), &self, &other), NonceTable::Event::kRestart);
  int warned = 0;
  for (int i = 1; i <= 30; ++i) {
    const auto now = t0 + milliseconds(100 + 100 * i);
    warned += t.heard("loader-2", i % 2 ? 33 : 44, 0, "", now, &self, &other) == NonceTable::Event::kDuplicate;
  }
  EXPECT_EQ(warned, 1);
  EXPECT_EQ(t.duplicates(), 1u);
  // a known nonce is the same process, however long it was silent; one silent for longer than
  // `forget` (22, last heard at 4.6 s) is forgotten, so its nonce reads as new again
  EXPECT_EQ(t.heard("loader-1", 11, 0, "", t0 + milliseconds(10000), &self, &other), NonceTable::Event::kNone);
  EXPECT_EQ(t.heard("loader-1", 22, 0, "", t0 + milliseconds(10001), &self, &other), NonceTable::Event::kRestart);
  EXPECT_EQ(other.nonce, 11u);
  // made-up names do not grow the table without bound
  for (size_t i = 0; i < NonceTable::kMaxNames + 100; ++i)
    t.heard("x-" + std::to_string(i), 5, 0, "", t0 + milliseconds(20000), &self, &other);
  EXPECT_LE(t.size(), NonceTable::kMaxNames);
}

// the learner rank's side: every message carries its sender's nonce; a sender restarted under its
// id is logged as a restart, and two live senders with one id get exactly one warning.
TEST(BatchChannel, RestartedSenderIsARestartTwoLiveSendersWithOneIdAreWarnedOnce) {
  const auto cfg = test_config("nonce");
  BatchReceiver rx(cfg, 0);
  auto one_batch = [&](uint32_t id, uint64_t nonce) {
    std::thread t([&cfg, id, nonce] {
      SenderOptions opt;
      opt.nonce = nonce;
      BatchSender tx(cfg, id, opt);
      EXPECT_EQ(tx.nonce(), nonce);
      SyntheticBatch g(cfg, "play_goal", proto::GOAL_STATE, proto::OBS_STATE, 4);
      g.fill(id, 0);
      EXPECT_GE(tx.send(g.view(), 10000), 0) << "no credit within 10 s";
      for (int i = 0; i < 20; ++i) tx.poll(10);
    });
    const BatchView* v = rx.next("play_goal", 10000);
    EXPECT_NE(v, nullptr) << "no batch from loader-" << id;
    const uint64_t got = v ? v->loader_nonce : 0;
    t.join();
    return got;
  };
  EXPECT_EQ(one_batch(4, 111), 111u);
  EXPECT_EQ(one_batch(4, 222), 222u);  // the first sender is gone: the same id again is a restart
  EXPECT_EQ(rx.restarts(), 1u);
  EXPECT_EQ(rx.duplicate_ids(), 0u);

  ::testing::internal::CaptureStderr();
  {
    SenderOptions oc, od;
    oc.nonce = 333;
    od.nonce = 444;
    BatchSender c(cfg, 6, oc), d(cfg, 6, od);
    // both heartbeat until the rank has found them alive together (the grace before two nonces
    // count as two live processes is 1 s; up to 30 s on a loaded machine), then 2 s more: still
    // one warning
    auto until = std::chrono::steady_clock::now() + 30s;
    bool found = false;
    while (std::chrono::steady_clock::now() < until) {
      c.poll(0);
      d.poll(0);
      rx.poll(10);
      if (!found && rx.duplicate_ids() > 0) {
        found = true;
        until = std::chrono::steady_clock::now() + 2s;
      }
    }
  }
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(rx.duplicate_ids(), 1u);
  int lines = 0;
  for (size_t at = err.find("two processes send as loader-6"); at != std::string::npos;
       at = err.find("two processes send as loader-6", at + 1))
    ++lines;
  EXPECT_EQ(lines, 1) << err;
  EXPECT_NE(err.find("--loader-id"), std::string::npos) << "the warning says what to do: " << err;
  // a sender without an explicit nonce uses its process's
  BatchSender plain(cfg, 9);
  EXPECT_EQ(plain.nonce(), process_nonce());
}

TEST(Health, PeerTableAgesAndForgets) {
  PeerTable t(100);
  const auto t0 = PeerTable::Clock::now();
  EXPECT_TRUE(t.heard("loader-1", t0));
  EXPECT_FALSE(t.heard("loader-1", t0));
  t.describe("loader-1", "loader", 1);
  EXPECT_TRUE(t.alive("loader-1", t0 + std::chrono::milliseconds(50)));
  EXPECT_FALSE(t.alive("loader-1", t0 + std::chrono::milliseconds(150)));
  auto s = t.snapshot(t0 + std::chrono::milliseconds(150));
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s[0].role(), "loader");
  EXPECT_EQ(s[0].messages(), 2u);
  EXPECT_FALSE(s[0].alive());
  EXPECT_TRUE(t.snapshot(t0 + std::chrono::seconds(2)).empty());
}

}  // namespace
}  // namespace mcil::net
