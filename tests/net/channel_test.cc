// batch transport, params and telemetry within one process (threads), over ipc sockets.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <thread>
#include <tuple>
#include <utility>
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

// a subscriber that stops reading (a stopped or starved evaluator) while the learner publishes:
// its pipe fills, the publisher's sndhwm drops what does not fit, the newest among them. Once it
// reads again it must still get the newest, from the publisher's delayed re-send.
TEST(Params, SubscriberThatStoppedReadingGetsTheNewestOnceItReads) {
  auto cfg = test_config("stalled");
  // a ZeroMQ heartbeat timeout would drop the stalled connection and its reconnect would be sent
  // the latest as a joiner: keep the connection, as a stall shorter than the timeout does
  cfg.mutable_net()->set_peer_timeout_ms(60000);
  ParamsPublisher pub(cfg);
  zmq::context_t ctx(1);
  zmq::socket_t stalled(ctx, zmq::socket_type::sub);  // not conflated, one message of room
  set_common_options(stalled, cfg.net());
  stalled.set(zmq::sockopt::rcvhwm, 1);
  stalled.set(zmq::sockopt::subscribe, "");
  curve_client(stalled, cfg.net(), Channel::kParams);
  connect_or_throw(stalled, cfg.net().params_endpoint(), "stalled subscriber");
  const auto join_until = std::chrono::steady_clock::now() + 10s;
  while (pub.joins() == 0 && std::chrono::steady_clock::now() < join_until) std::this_thread::sleep_for(10ms);
  ASSERT_EQ(pub.joins(), 1u) << "the subscriber did not join within 10 s";
  // 8 MB each: more than the socket buffers hold, so three or four of the ten fill every queue
  std::vector<float> p(2 << 20, 1.f);
  constexpr int kPublications = 10;
  // each publication is handed to the sending thread only after the one before went out (sent()
  // counts re-sends too, but none is due within the loop's first second)
  for (int s = 1; s <= kPublications; ++s) {
    const uint64_t before = pub.sent();
    pub.publish(s, 1, p);
    const auto until = std::chrono::steady_clock::now() + 10s;
    while (pub.sent() == before && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(1ms);
    ASSERT_GT(pub.sent(), before) << "publication " << s << " did not go out within 10 s";
  }
  std::vector<int64_t> got;
  const auto until = std::chrono::steady_clock::now() + 15s;
  proto::Params params;
  while ((got.empty() || got.back() != kPublications) && std::chrono::steady_clock::now() < until) {
    zmq::message_t m;
    if (!stalled.recv(m, zmq::recv_flags::dontwait)) {
      std::this_thread::sleep_for(5ms);
      continue;
    }
    EnvelopeView env;
    std::string what;
    ASSERT_EQ(read_envelope(bytes_of(m), config_hash(cfg), proto::PARAMS, &env, &what), Drop::kNone) << what;
    ASSERT_TRUE(params.ParseFromArray(env.payload.data(), static_cast<int>(env.payload.size())));
    got.push_back(params.step());
  }
  ASSERT_FALSE(got.empty()) << "the stalled subscriber got nothing";
  EXPECT_LT(got.size(), size_t(kPublications))
      << "nothing was dropped: the queues held all ten, the test shows nothing";
  EXPECT_EQ(got.back(), kPublications) << "the newest publication never reached it; it got " << got.size()
                                       << ", the last step " << got.back();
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

// ---------------------------------------------------------------------------------------------
// CURVE (net/README.md "CURVE"): each binding socket admits one role's keys. For each socket a
// client with a stranger's key (a valid CURVE key on no allow-list), with another role's key,
// expecting a fake server key, or without CURVE gets nothing delivered; the role's own key works;
// and a server with a key of its own (an impostor) gets nothing from a genuine client.

// a key set (`mcil net-keygen`) in a private directory for one test, an unrelated key set
// (strangers and impostors), and copies of the first that differ from it in chosen files.
class TestKeys {
 public:
  explicit TestKeys(const std::string& tag)
      : dir_("/tmp/mcil-net-" + std::to_string(getpid()) + "-" + tag + "-keys"), other_(dir_ + "-other") {
    curve_keygen(dir_);
    curve_keygen(other_);
  }
  ~TestKeys() {
    std::error_code ec;
    for (const auto& d : made_) std::filesystem::remove_all(d, ec);
    std::filesystem::remove_all(dir_, ec);
    std::filesystem::remove_all(other_, ec);
  }
  const std::string& dir() const { return dir_; }
  const std::string& other() const { return other_; }

  // a copy of the key set (only the files in `keep`, when given) with each (file, source) of
  // `replace` copied over it.
  std::string variant(const std::string& name, const std::vector<std::pair<std::string, std::string>>& replace,
                      const std::vector<std::string>& keep = {}) {
    namespace fs = std::filesystem;
    const std::string d = dir_ + "-" + name;
    fs::remove_all(d);
    fs::create_directories(d);
    for (const auto& e : fs::directory_iterator(dir_)) {
      const std::string f = e.path().filename().string();
      if (keep.empty() || std::find(keep.begin(), keep.end(), f) != keep.end()) fs::copy_file(e.path(), d + "/" + f);
    }
    for (const auto& [file, from] : replace) {
      fs::remove(d + "/" + file);
      fs::copy_file(from, d + "/" + file);
    }
    made_.push_back(d);
    return d;
  }
  // `role`'s pair is the unrelated set's: a valid CURVE key that no socket admits.
  std::string stranger(const std::string& role) { return swapped("stranger-" + role, role, other_, role); }
  // `role`'s pair is this set's pair of `as`: the valid key of another role.
  std::string as(const std::string& role, const std::string& other_role) {
    return swapped(role + "-as-" + other_role, role, dir_, other_role);
  }
  // `server`'s public key is another one: its clients expect a fake server.
  std::string fake_server(const std::string& server) {
    return variant("fake-" + server, {{server + ".pub", other_ + "/" + server + ".pub"}});
  }
  // `server`'s pair is another one: a server that no client expects (the other roles' keys as they are).
  std::string impostor(const std::string& server) { return swapped("impostor-" + server, server, other_, server); }
  // just `files` of the set: what one role's process needs.
  std::string only(const std::string& name, const std::vector<std::string>& files) {
    return variant("only-" + name, {}, files);
  }

 private:
  std::string swapped(const std::string& name, const std::string& role, const std::string& from_dir,
                      const std::string& from_role) {
    return variant(name, {{role + ".pub", from_dir + "/" + from_role + ".pub"},
                          {role + ".secret", from_dir + "/" + from_role + ".secret"}});
  }
  std::string dir_, other_;
  std::vector<std::string> made_;
};

proto::Config with_keys(proto::Config c, const std::string& dir) {
  c.mutable_net()->set_curve_key_dir(dir);
  return c;
}

// waits up to `limit` for `done()`.
template <class F>
bool eventually(F done, std::chrono::milliseconds limit) {
  const auto until = std::chrono::steady_clock::now() + limit;
  while (!done()) {
    if (std::chrono::steady_clock::now() >= until) return false;
    std::this_thread::sleep_for(10ms);
  }
  return true;
}

// a loader of config `c` sending play_goal batches until `stop`; `sent` counts those a rank took.
void send_until(const proto::Config& c, uint32_t id, std::atomic<bool>* stop, std::atomic<int>* sent) {
  BatchSender tx(c, id);
  SyntheticBatch g(c, "play_goal", proto::GOAL_STATE, proto::OBS_STATE, 4);
  while (!*stop)
    if (tx.send(g.view(), 50) >= 0) ++*sent;
}

TEST(Curve, KeygenWritesAPrivatePairPerRoleAndMissingKeysAreNamed) {
  namespace fs = std::filesystem;
  TestKeys keys("curve-keygen");
  EXPECT_EQ(fs::status(keys.dir()).permissions() & fs::perms::all, fs::perms::owner_all) << "the directory is 0700";
  std::set<std::string> seen;
  for (const char* role : kKeyRoles)
    for (const char* ext : {".pub", ".secret"}) {
      const std::string f = keys.dir() + "/" + role + ext;
      ASSERT_TRUE(fs::exists(f)) << f;
      EXPECT_EQ(fs::status(f).permissions() & fs::perms::all, fs::perms::owner_read | fs::perms::owner_write) << f;
      std::ifstream in(f);
      std::string k;
      in >> k;
      EXPECT_EQ(k.size(), 40u) << f;
      EXPECT_TRUE(seen.insert(k).second) << "the same key twice: " << f;
    }
  EXPECT_EQ(seen.size(), 8u);

  const auto cfg = test_config("curve-keygen");
  auto expect_error = [](auto make, const std::string& want) {
    try {
      make();
      ADD_FAILURE() << "no error; wanted one naming " << want;
    } catch (const NetError& e) {
      EXPECT_NE(std::string(e.what()).find(want), std::string::npos) << e.what();
    }
  };
  // each side names the file it lacks: a learner rank its secret, a loader the learner's public
  // key, the params publisher the evaluators' key, the dashboard its secret
  expect_error([&] { BatchReceiver r(with_keys(cfg, keys.only("no-learner-secret", {"loader.pub"})), 0); },
               "learner.secret");
  expect_error([&] { BatchSender s(with_keys(cfg, keys.only("no-learner-pub", {"loader.secret"})), 1); },
               "learner.pub");
  expect_error([&] { ParamsPublisher p(with_keys(cfg, keys.only("no-evaluator-pub", {"learner.secret"}))); },
               "evaluator.pub");
  expect_error(
      [&] {
        TelemetryCollector c(with_keys(cfg, keys.only("no-dashboard-secret", {"learner.pub", "evaluator.pub"})));
      },
      "dashboard.secret");
  // a damaged key is named
  const std::string damaged = keys.variant("damaged", {});
  {
    std::ofstream out(damaged + "/loader.pub", std::ios::trunc);
    out << "not a key\n";
  }
  expect_error([&] { BatchReceiver r(with_keys(cfg, damaged), 0); }, "loader.pub is not a 40-character z85 key");
  // a directory of the old layout (one client pair for every role) says to make per-role keys
  const std::string old = keys.dir() + "-old";
  fs::create_directories(old);
  for (const char* f : {"server.pub", "server.secret", "client.pub", "client.secret"})
    fs::copy_file(keys.dir() + "/loader" + (std::string(f).find(".pub") != std::string::npos ? ".pub" : ".secret"),
                  old + "/" + f, fs::copy_options::overwrite_existing);
  expect_error([&] { BatchReceiver r(with_keys(cfg, old), 0); }, "old layout");
  fs::remove_all(old);
}

// the batch socket (learner rank): loader keys only.
TEST(Curve, BatchSocketTakesLoaderKeysOnly) {
  TestKeys keys("curve-batch");
  const auto cfg = test_config("curve-batch", {"net.curve_key_dir=" + keys.dir()});
  BatchReceiver rx(cfg, 0);
  struct Intruder {
    std::string what;
    proto::Config cfg;
    std::atomic<int> sent{0};
  };
  std::vector<std::unique_ptr<Intruder>> intruders;
  auto add = [&](const std::string& what, const std::string& dir) {
    auto i = std::make_unique<Intruder>();
    i->what = what;
    i->cfg = with_keys(cfg, dir);
    intruders.push_back(std::move(i));
  };
  add("a stranger's loader key", keys.stranger("loader"));
  add("an evaluator's key", keys.as("loader", "evaluator"));
  add("the dashboard's key", keys.as("loader", "dashboard"));
  add("a fake learner key (it expects another server)", keys.fake_server("learner"));
  add("no CURVE", "");
  std::atomic<bool> stop{false};
  std::vector<std::thread> threads;
  for (size_t k = 0; k < intruders.size(); ++k)
    threads.emplace_back(send_until, intruders[k]->cfg, uint32_t(60 + k), &stop, &intruders[k]->sent);
  // the loader holds its own secret and the learner's public key, nothing else
  const auto loader_cfg = with_keys(cfg, keys.only("loader", {"loader.secret", "learner.pub"}));
  std::thread good(send_batches, loader_cfg, 7, 10, nullptr, "");
  int delivered = 0;  // (no ASSERT while threads run: they must be joined)
  for (; delivered < 10; ++delivered) {
    const BatchView* v = rx.next("", 5000);
    if (!v) break;
    EXPECT_EQ(v->loader_id, 7u);
  }
  EXPECT_EQ(delivered, 10) << "the loader's batches did not all arrive";
  good.join();
  // the three keys of no loader were refused by the rank's ZAP handler, each retrying
  EXPECT_TRUE(eventually([&] { return rx.auth_refused_keys() >= 3; }, 5000ms)) << rx.auth_refused_keys();
  EXPECT_EQ(rx.next("", 300), nullptr) << "a batch from an intruder";
  stop = true;
  for (auto& t : threads) t.join();
  for (const auto& i : intruders) EXPECT_EQ(i->sent.load(), 0) << i->what << " got credit";
  EXPECT_EQ(rx.batches(), 10u);
  // the fake-server client and the plain one never got as far as the key check
  EXPECT_EQ(rx.auth_refused_keys(), 3u);
  for (const auto& p : rx.peers()) EXPECT_EQ(p.sender(), "loader-7") << "an intruder was heard";

  // an impostor rank (a learner key pair of its own) gets nothing from a genuine loader
  BatchReceiver fake(with_keys(cfg, keys.impostor("learner")), 0,
                     ReceiverOptions{cfg.net().batch_endpoint() + "-impostor", {}});
  auto to_fake_cfg = with_keys(cfg, keys.dir());
  to_fake_cfg.mutable_net()->set_batch_endpoint(fake.endpoint());
  std::atomic<bool> stop_fake{false};
  std::atomic<int> to_fake{0};
  std::thread victim(send_until, to_fake_cfg, uint32_t(8), &stop_fake, &to_fake);
  int got = 0;
  const auto until = std::chrono::steady_clock::now() + 500ms;
  while (std::chrono::steady_clock::now() < until) got += fake.next("", 20) != nullptr;
  stop_fake = true;
  victim.join();
  EXPECT_EQ(got, 0) << "an impostor rank received batches";
  EXPECT_EQ(to_fake.load(), 0) << "a genuine loader took credit from an impostor";
  EXPECT_TRUE(fake.peers().empty()) << "the impostor heard the loader";
}

// the params publisher (learner rank 0): evaluator keys only; a loader key cannot subscribe.
TEST(Curve, ParamsGoToEvaluatorKeysOnly) {
  TestKeys keys("curve-params");
  const auto cfg = test_config("curve-params", {"net.curve_key_dir=" + keys.dir()});
  // the publisher needs only the learner's secret and the evaluators' public key
  ParamsPublisher pub(with_keys(cfg, keys.only("learner", {"learner.secret", "evaluator.pub"})));
  std::vector<std::pair<std::string, std::unique_ptr<ParamsSubscriber>>> intruders;
  auto add = [&](const std::string& what, const std::string& dir) {
    intruders.emplace_back(what, std::make_unique<ParamsSubscriber>(with_keys(cfg, dir)));
  };
  add("a stranger's evaluator key", keys.stranger("evaluator"));
  add("a loader's key", keys.as("evaluator", "loader"));
  add("the dashboard's key", keys.as("evaluator", "dashboard"));
  add("a fake learner key (it expects another server)", keys.fake_server("learner"));
  add("no CURVE", "");
  ParamsSubscriber sub(with_keys(cfg, keys.only("evaluator", {"evaluator.secret", "learner.pub"})));
  const std::vector<float> p(64, 0.25f);
  pub.publish(1, 7, p);
  const ParamsView* v = sub.next(5000);
  ASSERT_NE(v, nullptr) << "an evaluator key got no parameters";
  EXPECT_EQ(v->step, 1);
  EXPECT_TRUE(eventually([&] { return pub.auth_refused_keys() >= 3; }, 5000ms)) << pub.auth_refused_keys();
  // a second publication; a subscriber that had got in would also have been re-sent the first
  pub.publish(2, 7, p);
  v = sub.next(5000);
  ASSERT_NE(v, nullptr);
  EXPECT_EQ(v->step, 2);
  std::vector<int> got(intruders.size(), 0);
  const auto until = std::chrono::steady_clock::now() + 300ms;
  while (std::chrono::steady_clock::now() < until)
    for (size_t i = 0; i < intruders.size(); ++i) got[i] += intruders[i].second->next(10) != nullptr;
  for (size_t i = 0; i < intruders.size(); ++i) EXPECT_EQ(got[i], 0) << intruders[i].first << " got parameters";
  EXPECT_EQ(pub.auth_refused_keys(), 3u);

  // an impostor publisher (a learner key pair of its own) gets no evaluator to take its parameters
  const std::string fake_ep = cfg.net().params_endpoint() + "-impostor";
  ParamsPublisher fake(with_keys(cfg, keys.impostor("learner")), "learner-0", fake_ep);
  ParamsSubscriber victim(cfg, 0, fake_ep);
  fake.publish(3, 7, p);
  EXPECT_EQ(victim.next(500), nullptr) << "an evaluator took parameters from an impostor";
  EXPECT_EQ(fake.joins(), 0u) << "an evaluator subscribed to an impostor";
}

// the dashboard's socket of `stream` admits `role`'s key only: publishers with a stranger's key,
// with each of `wrong_roles`' keys, expecting a fake dashboard key or without CURVE deliver
// nothing, not even a hello; the right key may not send the other stream's kind; an impostor
// dashboard hears nothing from a genuine publisher.
void expect_dashboard_takes_only(const std::string& tag, Stream stream, const std::string& role,
                                 const std::vector<std::string>& wrong_roles) {
  TestKeys keys(tag);
  const auto cfg = test_config(tag, {"net.curve_key_dir=" + keys.dir()});
  TelemetryCollector dash(with_keys(cfg, keys.only("dashboard", {"dashboard.secret", "learner.pub", "evaluator.pub"})));
  std::vector<std::pair<std::string, std::unique_ptr<TelemetryPublisher>>> intruders;
  uint32_t id = 60;
  auto add = [&](const std::string& what, const std::string& dir) {
    intruders.emplace_back(what, std::make_unique<TelemetryPublisher>(with_keys(cfg, dir), stream, "intruder", id++));
  };
  add("a stranger's " + role + " key", keys.stranger(role));
  for (const auto& w : wrong_roles) add("the " + w + "'s key", keys.as(role, w));
  add("a fake dashboard key (it expects another server)", keys.fake_server("dashboard"));
  add("no CURVE", "");
  TelemetryPublisher good(with_keys(cfg, keys.only(role, {role + ".secret", "dashboard.pub"})), stream, role, 0);
  const proto::MessageKind own = stream == Stream::kMetrics ? proto::METRICS : proto::EVAL_RESULT;
  // what the role's publisher sent before it was connected comes as its history on attaching
  const proto::MessageKind own_history = stream == Stream::kMetrics ? proto::METRICS_HISTORY : proto::RESULTS_HISTORY;
  auto publish = [&](TelemetryPublisher& to, int64_t i, bool own_kind) {
    if ((stream == Stream::kMetrics) == own_kind) {
      proto::Metrics m;
      m.set_step(i);
      to.send(m);
    } else {
      proto::EvalResult r;
      r.set_param_step(i);
      r.set_task("open_drawer");
      to.send(r);
    }
  };
  std::map<std::string, int> heard;  // messages (hello, heartbeats, own kind) by sender
  auto count = [&](const std::string& who) {
    auto it = heard.find(who);
    return it == heard.end() ? 0 : it->second;
  };
  const uint64_t refused_want = 1 + wrong_roles.size();  // the stranger and each wrong role
  auto deadline = std::chrono::steady_clock::now() + 10s;
  bool settled = false;
  for (int64_t i = 1; std::chrono::steady_clock::now() < deadline; ++i) {
    publish(good, i, true);
    for (auto& in : intruders) publish(*in.second, i, true);
    while (const Telemetry* t = dash.next(20)) {
      ++heard[t->sender];
      EXPECT_TRUE(t->kind == own || t->kind == own_history || t->kind == proto::HELLO || t->kind == proto::HEARTBEAT)
          << t->kind;
    }
    if (!settled && count(good.name()) > 0 && dash.auth_refused_keys() >= refused_want) {
      settled = true;
      deadline = std::chrono::steady_clock::now() + 300ms;  // then a while longer: nothing else comes
    }
  }
  EXPECT_TRUE(settled) << "heard the " << role << " " << count(good.name()) << " times, refused "
                       << dash.auth_refused_keys() << " keys";
  EXPECT_GT(count(good.name()), 0) << "the " << role << "'s key delivered nothing";
  for (const auto& in : intruders) EXPECT_EQ(count(in.second->name()), 0) << in.first << " delivered";
  EXPECT_EQ(heard.size(), 1u) << "someone besides the " << role << " was heard";
  EXPECT_EQ(dash.auth_refused_keys(), refused_want);
  EXPECT_EQ(dash.drops().total(), 0u);
  // the right key, the other stream's kind: dropped by name
  publish(good, 1, false);
  const auto kinds_until = std::chrono::steady_clock::now() + 3s;
  while (dash.drops().count(Drop::kKind) == 0 && std::chrono::steady_clock::now() < kinds_until) {
    if (const Telemetry* t = dash.next(20)) {
      EXPECT_TRUE(t->kind == proto::HELLO || t->kind == proto::HEARTBEAT) << t->kind;
    }
  }
  EXPECT_EQ(dash.drops().count(Drop::kKind), 1u) << "the other stream's kind was not refused";

  // an impostor dashboard (a dashboard key pair of its own) hears nothing from a genuine publisher
  const std::string fake_metrics = cfg.net().metrics_endpoint() + "-impostor",
                    fake_results = cfg.net().results_endpoint() + "-impostor";
  TelemetryCollector fake(with_keys(cfg, keys.impostor("dashboard")), fake_metrics, fake_results);
  TelemetryPublisher victim(cfg, stream, role, 1, stream == Stream::kMetrics ? fake_metrics : fake_results);
  int to_fake = 0;
  const auto until = std::chrono::steady_clock::now() + 500ms;
  for (int64_t i = 1; std::chrono::steady_clock::now() < until; ++i) {
    publish(victim, i, true);
    to_fake += fake.next(20) != nullptr;
  }
  EXPECT_EQ(to_fake, 0) << "a genuine " << role << " talked to an impostor dashboard";
  EXPECT_TRUE(fake.peers().empty());
}

// the dashboard's metrics socket: the learner's key only.
TEST(Curve, MetricsSocketTakesTheLearnerKeyOnly) {
  expect_dashboard_takes_only("curve-metrics", Stream::kMetrics, "learner", {"evaluator", "loader"});
}

// the dashboard's results socket: evaluator keys only.
TEST(Curve, ResultsSocketTakesEvaluatorKeysOnly) {
  expect_dashboard_takes_only("curve-results", Stream::kResults, "evaluator", {"learner", "loader"});
}

// further keys (<role>.<name>.pub beside the role's own) are admitted as that role, and only there.
TEST(Curve, FurtherKeysAreAdmittedForTheirRoleOnly) {
  TestKeys keys("curve-extra");
  const std::string node7_pub = keys.other() + "/loader.pub";  // a loader's own pair, from elsewhere
  const auto cfg = test_config("curve-extra");
  BatchReceiver admits(with_keys(cfg, keys.variant("as-loader", {{"loader.node7.pub", node7_pub}})), 0,
                       ReceiverOptions{cfg.net().batch_endpoint() + "-a", {}});
  BatchReceiver refuses(with_keys(cfg, keys.variant("as-evaluator", {{"evaluator.node7.pub", node7_pub}})), 0,
                        ReceiverOptions{cfg.net().batch_endpoint() + "-b", {}});
  const std::string node7 = keys.variant("node7", {{"loader.secret", keys.other() + "/loader.secret"}});
  auto to = [&](const std::string& endpoint) {
    auto c = with_keys(cfg, node7);
    c.mutable_net()->set_batch_endpoint(endpoint);
    return c;
  };
  std::atomic<bool> stop{false};
  std::atomic<int> to_a{0}, to_b{0};
  std::thread ta(send_until, to(admits.endpoint()), uint32_t(71), &stop, &to_a);
  std::thread tb(send_until, to(refuses.endpoint()), uint32_t(72), &stop, &to_b);
  int got_a = 0, got_b = 0;
  auto until = std::chrono::steady_clock::now() + 5s;
  while (std::chrono::steady_clock::now() < until && (got_a < 3 || refuses.auth_refused_keys() == 0)) {
    got_a += admits.next("", 10) != nullptr;
    got_b += refuses.next("", 10) != nullptr;
  }
  until = std::chrono::steady_clock::now() + 200ms;
  while (std::chrono::steady_clock::now() < until) got_b += refuses.next("", 10) != nullptr;
  stop = true;
  ta.join();
  tb.join();
  EXPECT_GE(got_a, 3) << "loader.node7.pub did not admit its loader";
  EXPECT_EQ(got_b, 0) << "evaluator.node7.pub admitted a loader to the batch socket";
  EXPECT_EQ(to_b.load(), 0);
  EXPECT_EQ(refuses.auth_refused_keys(), 1u);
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
